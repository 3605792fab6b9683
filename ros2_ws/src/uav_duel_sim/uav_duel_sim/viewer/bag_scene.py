"""`python -m uav_duel_sim.viewer.bag_scene BAG`: a bag with its arenas drawn, as one MCAP file Foxglove opens.

    python -m uav_duel_sim.viewer.bag_scene runs/demo-x/bag                 # -> runs/demo-x/bag_scene.mcap
    python -m uav_duel_sim.viewer.bag_scene BAG --out scene.mcap --rate-hz 0   # one scene per state

The output holds every message of the bag as it is (its schemas, channels and metadata) plus, for each
arena namespace with a state topic, ``<ns>/arena/scene`` (foxglove.SceneUpdate) drawn by the live viewer's
code (viewer.frames, viewer.scene) from the recorded states at their log times: at most `--rate-hz` scenes
per second of log time, with the shots and hits of every recorded step (a bag has them all). The arena's
constants come from the bag's ``arena_params:<ns>`` custom data (the recorder's), else the defaults with the
team size of the first state. The bag itself is not touched.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from foxglove.messages import SceneUpdate
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from uav_duel_sim import convert, ros_topics
from uav_duel_sim.bag.mcap_bag import BagError, bag_files
from uav_duel_sim.bag.resim import bag_arena_params
from uav_duel_sim.core.params import ArenaParams
from uav_duel_sim.viewer.frames import STATE_DECODERS
from uav_duel_sim.viewer.scene import SceneTrack

log = logging.getLogger("bag_scene")


class _Arena:
    """One arena namespace of the bag: its scene channel and track."""

    def __init__(
        self, namespace: str, state_type: str, params: ArenaParams, channel_id: int, linger_s: float
    ) -> None:
        self.namespace, self.channel_id = namespace, channel_id
        self.track = SceneTrack(params, label=namespace.strip("/"), linger_s=linger_s)
        self.decoder = STATE_DECODERS[state_type].make(params)
        self.next_ns = 0
        self.scenes = self.undrawable = 0


def _namespace(topic: str, type_name: str) -> str | None:
    """The arena namespace of a state topic ('/' for the root), None if `topic` is no state topic."""
    for spec in ros_topics.arena_topic_specs([]):
        ns = ros_topics.topic_namespace(topic, spec.name)
        if spec.type_name == type_name and type_name in STATE_DECODERS and ns is not None:
            return ns
    return None


def write_scene_bag(
    bag: Path, out: Path, rate_hz: float = 20.0, linger_s: float = 0.5, arena_index: int = 0
) -> dict[str, int]:
    """Copy `bag` into `out` with a scene channel per arena; returns scenes written per namespace."""
    stored = bag_arena_params(bag) if bag.is_dir() else {}
    period_ns = int(1e9 / rate_hz) if rate_hz > 0 else 0
    scene_schema = SceneUpdate.get_schema()
    arenas: dict[str, _Arena] = {}
    with open(out, "wb") as fh:
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="uav_duel_sim bag_scene")
        schema_ids: dict[tuple[str, str, bytes], int] = {}
        channel_ids: dict[str, int] = {}

        def schema_id(name: str, encoding: str, data: bytes) -> int:
            key = (name, encoding, data)
            if key not in schema_ids:
                schema_ids[key] = w.register_schema(name=name, encoding=encoding, data=data)
            return schema_ids[key]

        for path in bag_files(bag):
            with open(path, "rb") as src:
                try:
                    reader = make_reader(src)
                    reader.get_summary()
                except McapError as exc:  # no MCAP, or an unfinished one (no summary)
                    raise BagError(
                        f"{path} is not a finished MCAP file ({exc}); an unfinished bag is made whole with "
                        f"python -m uav_duel_sim.bag.recover {path.parent}"
                    ) from None
                for schema, channel, msg in reader.iter_messages(log_time_order=True):
                    cid = channel_ids.get(channel.topic)
                    if cid is None:
                        sid = (
                            schema_id(schema.name, schema.encoding, schema.data) if schema is not None else 0
                        )
                        cid = channel_ids[channel.topic] = w.register_channel(
                            topic=channel.topic,
                            message_encoding=channel.message_encoding,
                            schema_id=sid,
                            metadata=dict(channel.metadata),
                        )
                    w.add_message(cid, log_time=msg.log_time, data=msg.data, publish_time=msg.publish_time, sequence=msg.sequence)  # fmt: skip
                    ns = _namespace(channel.topic, schema.name if schema is not None else "")
                    if ns is None:
                        continue
                    arena = arenas.get(ns)
                    if arena is None:
                        params = stored.get(ns) or stored.get("*") or ArenaParams()
                        sid = schema_id(scene_schema.name, scene_schema.encoding, scene_schema.data)
                        scene_topic = ros_topics.arena_topic(ns, ros_topics.SCENE_TOPIC)
                        scid = w.register_channel(
                            topic=scene_topic, message_encoding="protobuf", schema_id=sid
                        )
                        arena = arenas[ns] = _Arena(ns, schema.name, params, scid, linger_s)
                    _draw(w, arena, schema.name, msg.data, msg.log_time, period_ns, arena_index)
        w.finish()
    return {ns: a.scenes for ns, a in arenas.items()}


def _draw(w: Writer, arena: _Arena, type_name: str, data: bytes, t: int, period_ns: int, index: int) -> None:
    try:
        frame = STATE_DECODERS[type_name].frame(data, index, arena.decoder)
    except convert.MessageError as exc:
        arena.undrawable += 1
        if arena.undrawable == 1:
            log.warning("%s: a state that cannot be drawn (%s); more are counted", arena.namespace, exc)
        return
    if frame is None:
        return
    arena.track.add(frame, t)
    if t >= arena.next_ns:
        scene = arena.track.scene(t)
        if scene is not None:
            w.add_message(arena.channel_id, log_time=t, data=scene.encode(), publish_time=t)
            arena.scenes += 1
            arena.next_ns = t + period_ns


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bag_scene", description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", type=Path, help="bag directory or .mcap file")
    ap.add_argument("--out", type=Path, help="output .mcap (default: BAG_scene.mcap beside the bag)")
    ap.add_argument(
        "--rate-hz", type=float, default=20.0, help="scenes per second of log time (0 = every state)"
    )
    ap.add_argument(
        "--linger-s", type=float, default=0.5, help="seconds of log time a shot or hit stays drawn"
    )
    ap.add_argument("--arena-index", type=int, default=0, help="arena to draw of a state holding several")
    args = ap.parse_args([a for a in (sys.argv[1:] if argv is None else argv) if a != "--ros-args"])
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    bag = args.bag.resolve()
    out = args.out or bag.with_name(f"{bag.stem if bag.is_file() else bag.name}_scene.mcap")
    try:
        scenes = write_scene_bag(bag, out, args.rate_hz, args.linger_s, args.arena_index)
    except (BagError, OSError, ValueError) as exc:
        log.error("bag_scene: %s", exc)
        out.unlink(missing_ok=True)  # no half-written file left behind
        return 2
    if not scenes:
        log.error("bag_scene: %s holds no arena state to draw (wrote the copy to %s anyway)", bag, out)
        return 1
    log.info(
        "wrote %s: the bag's messages and %s",
        out,
        ", ".join(f"{n} scenes of {ns}" for ns, n in scenes.items()),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
