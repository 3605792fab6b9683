"""A small Foxglove WebSocket client for tests: the protocol the Foxglove app speaks, over a real socket.

The server (the Foxglove SDK) sends JSON text frames (``serverInfo``, ``advertise``, ``unadvertise``,
``status``) and binary frames; a message is opcode 0x01, uint32 subscription id, uint64 log time (both
little endian), then the payload. The client subscribes with ``{"op": "subscribe", "subscriptions":
[{"id", "channelId"}]}``. Decoders build from what a channel advertises, as the app does: ``ros2msg``
schema text + ``cdr`` with mcap's ROS 2 decoder, ``protobuf`` (base64 FileDescriptorSet) with protobuf,
``jsonschema`` + ``json`` with json. Client publishing: ``advertise`` a channel, ``publish`` on it.
"""

from __future__ import annotations

import base64
import json
import struct
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

from websockets.sync.client import ClientConnection, connect

# foxglove-sdk 0.30 speaks the protocol under this name (the earlier ws-protocol name was
# foxglove.websocket.v1); the app offers both.
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
_MESSAGE_DATA = 0x01
_HEADER = struct.Struct("<BIQ")
_CLIENT_MESSAGE = struct.Struct("<BI")  # a client's message: opcode 0x01, uint32 client channel id


class FoxgloveClient:
    def __init__(self, url: str, timeout: float = 30.0) -> None:
        self.ws: ClientConnection = connect(
            url, subprotocols=SUBPROTOCOLS, open_timeout=timeout, max_size=None, legacy=True
        )
        self.channels: dict[str, dict[str, Any]] = {}  # topic -> advertised channel
        self.server_info: dict[str, Any] | None = None
        self.status: list[dict[str, Any]] = []
        self._subs: dict[int, str] = {}  # subscription id -> topic
        self.messages: dict[str, list[tuple[int, bytes]]] = defaultdict(list)  # topic -> (log time, payload)
        self._next_sub = 1

    @property
    def subprotocol(self) -> str | None:
        return self.ws.subprotocol

    def close(self) -> None:
        self.ws.close()

    def pump(self, timeout: float) -> bool:
        """Handle one frame from the server; False if none came within `timeout`."""
        try:
            frame = self.ws.recv(timeout=timeout)
        except TimeoutError:
            return False
        if isinstance(frame, str):
            msg = json.loads(frame)
            op = msg.get("op")
            if op == "serverInfo":
                self.server_info = msg
            elif op == "advertise":
                for ch in msg["channels"]:
                    self.channels[ch["topic"]] = ch
            elif op == "unadvertise":
                gone = set(msg["channelIds"])
                self.channels = {t: c for t, c in self.channels.items() if c["id"] not in gone}
            elif op == "status":
                self.status.append(msg)
            return True
        if frame and frame[0] == _MESSAGE_DATA:
            _, sub, log_time = _HEADER.unpack_from(frame)
            topic = self._subs.get(sub)
            if topic is not None:
                self.messages[topic].append((log_time, bytes(frame[_HEADER.size :])))
        return True

    def pump_until(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
            self.pump(min(left, 0.5))

    def subscribe(self, *topics: str, timeout: float = 30.0) -> None:
        self.pump_until(lambda: all(t in self.channels for t in topics), timeout, f"channels {topics}")
        subs = []
        for t in topics:
            self._subs[self._next_sub] = t
            subs.append({"id": self._next_sub, "channelId": self.channels[t]["id"]})
            self._next_sub += 1
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def advertise(self, channel_id: int, topic: str, schema_name: str, encoding: str = "json") -> None:
        """Advertise a client channel (client publishing, as the app's Teleop / Publish panels do)."""
        ch = {"id": channel_id, "topic": topic, "encoding": encoding, "schemaName": schema_name}
        self.ws.send(json.dumps({"op": "advertise", "channels": [ch]}))

    def publish(self, channel_id: int, payload: bytes) -> None:
        """One message on an advertised client channel: opcode 0x01, uint32 channel id, the payload."""
        self.ws.send(_CLIENT_MESSAGE.pack(_MESSAGE_DATA, channel_id) + payload)

    def unsubscribe_all(self) -> None:
        self.ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": list(self._subs)}))
        self._subs.clear()

    def decoder(self, topic: str) -> Callable[[bytes], Any]:
        """Decode `topic`'s payloads from its advertised schema (see the module docstring)."""
        ch = self.channels[topic]
        if ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg":
            from mcap.records import Schema
            from mcap_ros2.decoder import DecoderFactory

            schema = Schema(id=1, name=ch["schemaName"], encoding="ros2msg", data=ch["schema"].encode())
            decode = DecoderFactory().decoder_for("cdr", schema)
            assert decode is not None
            return decode
        if ch["encoding"] == "protobuf":
            from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

            files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(ch["schema"]))
            pool = descriptor_pool.DescriptorPool()
            for f in files.file:
                pool.Add(f)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(ch["schemaName"]))
            return cls.FromString
        if ch["encoding"] == "json":
            return json.loads
        raise ValueError(f"{topic}: no decoder for encoding {ch['encoding']!r}")


def main() -> None:
    """`python tests/support/foxglove_client.py URL TOPIC...`: subscribe, count until SIGINT/SIGTERM.

    The benchmark's watching client (a separate process, as the Foxglove app is). It retries the
    connection until the server is up and prints `received TOPIC N` per topic when stopped.
    """
    import signal
    import sys

    url, topics = sys.argv[1], sys.argv[2:]
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda s, _f: stop.append(s))
    signal.signal(signal.SIGTERM, lambda s, _f: stop.append(s))
    client = None
    while client is None and not stop:
        try:
            client = FoxgloveClient(url, timeout=5.0)
        except OSError:
            time.sleep(0.2)
    if client is None:
        return
    client.subscribe(*topics, timeout=60.0)
    while not stop:
        client.pump(0.2)
    for t in topics:
        print(f"received {t} {len(client.messages[t])}", flush=True)
    client.close()


if __name__ == "__main__":
    main()
