"""A rosbag2 bag in MCAP storage, written from raw CDR bytes and read back, without rclpy.

The layout is what Jazzy's ``ros2 bag record -s mcap`` produces, so that ``ros2 bag info/play``, rosbags,
Foxglove and the mcap tools read it:

    BAG_DIR/
      metadata.yaml          rosbag2_bagfile_information, version 9 (written at every split and at close)
      BAG_DIR_0.mcap         profile "ros2"; schemas "ros2msg" with the full definition text;
      BAG_DIR_1.mcap ...     channels "cdr" with offered_qos_profiles and topic_type_hash metadata;
                             a "rosbag2" metadata record {"serialized_metadata": <the bag info YAML>}

Chunks are zstd-compressed. The file is written without a user-space buffer, so once `flush()` (or a
full chunk) returns, every complete chunk is in the OS: after a crash or ``kill -9`` only the chunk
being filled is lost, and `uav_duel_sim.bag.recover` rebuilds a clean file and metadata.yaml.
"""

from __future__ import annotations

import io
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mcap
import yaml
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from .schema import dump_qos_profiles, full_definition_text, parse_qos_profiles, type_description_hash

__all__ = [
    "COMPRESSIONS",
    "METADATA_FILE",
    "METADATA_VERSION",
    "BagError",
    "BagWriter",
    "RawMessage",
    "TopicInfo",
    "bag_files",
    "bag_topics",
    "dump_metadata_yaml",
    "dump_yaml",
    "iter_raw_messages",
    "read_metadata",
]

METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9  # rosbag2 in Jazzy
ROS_DISTRO = "jazzy"
PROFILE = "ros2"
DEFAULT_CHUNK_SIZE = 1 << 20
COMPRESSIONS = ("zstd", "lz4", "none")  # chunk compressions BagWriter knows


class BagError(RuntimeError):
    """A bag that cannot be written or read (the text says which file and why)."""


@dataclass
class TopicInfo:
    """What a bag stores about one topic (rosbag2's TopicMetadata)."""

    name: str
    type_name: str
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ""
    serialization_format: str = "cdr"

    def __post_init__(self) -> None:
        if not self.type_description_hash:
            self.type_description_hash = type_description_hash(self.type_name)


@dataclass
class _FileStats:
    path: str
    message_count: int = 0
    start: int | None = None
    end: int | None = None

    def add(self, t: int) -> None:
        self.message_count += 1
        self.start = t if self.start is None else min(self.start, t)
        self.end = t if self.end is None else max(self.end, t)


class _Unbuffered(io.RawIOBase):
    """The file as mcap's Writer sees it: every write goes straight to the OS (one syscall per chunk)."""

    def __init__(self, path: Path) -> None:
        # owner-only: a bag holds every tagged message of the run (a replay source; docs/faults.md, Security)
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        self._pos = 0

    def writable(self) -> bool:
        return True

    def write(self, data: Any) -> int:  # type: ignore[override]
        view = memoryview(data)
        total = len(view)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        self._pos += total
        return total

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def fsync(self) -> None:
        os.fsync(self._fd)

    def close(self) -> None:
        if not self.closed:
            os.close(self._fd)
        super().close()


class _Stream:
    """Duck-typed stream handed to mcap's Writer (a RawIOBase would be wrapped in a BufferedWriter)."""

    def __init__(self, raw: _Unbuffered) -> None:
        self.raw = raw
        self.write = raw.write
        self.tell = raw.tell
        self.flush = raw.flush


class BagWriter:
    """Writes raw CDR messages into a rosbag2 MCAP bag directory; not thread-safe (one writer thread).

    `max_bytes` > 0 starts a new file once the current one reaches that size (checked after each
    chunk); `split()` starts one on demand (the recorder splits by episodes). `custom_data` goes into
    metadata.yaml's custom_data (strings only, as rosbag2 requires).
    """

    def __init__(
        self,
        bag_dir: str | os.PathLike[str],
        *,
        max_bytes: int = 0,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str = "zstd",
        custom_data: dict[str, str] | None = None,
        library: str = "",
    ) -> None:
        self.bag_dir = Path(bag_dir)
        if self.bag_dir.exists() and (not self.bag_dir.is_dir() or any(self.bag_dir.iterdir())):
            raise BagError(f"bag directory {self.bag_dir} already exists and is not empty (not overwritten)")
        self.bag_dir.mkdir(parents=True, exist_ok=True, mode=0o700)
        if compression not in COMPRESSIONS:
            raise BagError(f"compression must be zstd, lz4 or none, got {compression!r}")
        self._compression = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}.get(
            compression, CompressionType.NONE
        )
        self.max_bytes = int(max_bytes)
        self.chunk_size = int(chunk_size)
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.library = library or f"uav_duel_sim.bag (mcap-python {mcap.__version__})"
        self.topics: dict[str, TopicInfo] = {}
        self.counts: dict[str, int] = {}
        self.files: list[_FileStats] = []
        self._channel_ids: dict[str, int] = {}
        self._schema_ids: dict[str, int] = {}
        self._writer: Writer | None = None
        self._raw: _Unbuffered | None = None
        self._since_size_check = 0
        self.closed = False
        self._open_file()

    # ------------------------------------------------------------------ files
    @property
    def current_file(self) -> Path:
        return self.bag_dir / self.files[-1].path

    def _open_file(self) -> None:
        name = f"{self.bag_dir.name}_{len(self.files)}.mcap"
        self._raw = _Unbuffered(self.bag_dir / name)
        self._writer = Writer(
            _Stream(self._raw),  # type: ignore[arg-type]
            chunk_size=self.chunk_size,
            compression=self._compression,
        )
        self._writer.start(profile=PROFILE, library=self.library)
        self.files.append(_FileStats(name))
        self._channel_ids.clear()
        self._schema_ids.clear()
        for info in self.topics.values():
            self._register(info)

    def _close_file(self) -> None:
        assert self._writer is not None and self._raw is not None
        self._writer.add_metadata("rosbag2", {"serialized_metadata": self._bag_info_yaml()})
        self._writer.finish()
        self._raw.fsync()
        self._raw.close()
        self._writer = self._raw = None

    def _register(self, info: TopicInfo) -> None:
        assert self._writer is not None
        schema_id = self._schema_ids.get(info.type_name)
        if schema_id is None:
            text = full_definition_text(info.type_name)
            schema_id = self._writer.register_schema(info.type_name, "ros2msg", text.encode("utf-8"))
            self._schema_ids[info.type_name] = schema_id
        self._channel_ids[info.name] = self._writer.register_channel(
            topic=info.name,
            message_encoding=info.serialization_format,
            schema_id=schema_id,
            metadata={
                "offered_qos_profiles": dump_qos_profiles(info.offered_qos_profiles),
                "topic_type_hash": info.type_description_hash,
            },
        )

    # ------------------------------------------------------------------ writing
    def add_topic(self, info: TopicInfo) -> None:
        """Declare a topic (schema + channel in the current and every later file); once per name."""
        if info.name in self.topics:
            if self.topics[info.name].type_name != info.type_name:
                raise BagError(
                    f"topic {info.name} is already in the bag as {self.topics[info.name].type_name}, "
                    f"not {info.type_name}"
                )
            return
        self.topics[info.name] = info
        self.counts[info.name] = 0
        self._register(info)

    def write(self, topic: str, data: bytes, log_time: int, publish_time: int = 0, sequence: int = 0) -> None:
        """Append one serialized message; `log_time` is the receive time in ns (rosbag2's recv_timestamp)."""
        if self._writer is None:
            raise BagError("write on a closed BagWriter")
        channel = self._channel_ids.get(topic)
        if channel is None:
            raise BagError(f"topic {topic!r} was not declared with add_topic")
        self._writer.add_message(
            channel,
            log_time=log_time,
            data=data,
            publish_time=publish_time or log_time,
            sequence=sequence & 0xFFFFFFFF,
        )
        self.counts[topic] += 1
        self.files[-1].add(log_time)
        if self.max_bytes > 0:
            self._since_size_check += len(data) + 32
            if self._since_size_check >= min(self.chunk_size, self.max_bytes) // 4:
                self._since_size_check = 0
                if self._raw is not None and self._raw.tell() >= self.max_bytes:
                    self.split()

    def flush(self) -> None:
        """Close the chunk being filled and hand it to the OS (a crash after this loses none of it)."""
        if self._writer is not None:
            self._writer.flush()

    def split(self) -> None:
        """Finish the current file (and metadata.yaml) and continue in a new one (empty files are kept)."""
        if self._writer is None:
            raise BagError("split on a closed BagWriter")
        self._close_file()
        self._write_metadata_yaml()
        self._open_file()

    def close(self) -> None:
        """Finish the last file and write metadata.yaml; idempotent."""
        if self.closed:
            return
        if self._writer is not None:
            self._close_file()
        self._write_metadata_yaml()
        self.closed = True

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def bytes_written(self) -> int:
        """Bytes in finished files plus what the current file holds so far."""
        done = sum(
            (self.bag_dir / f.path).stat().st_size
            for f in self.files[:-1]
            if (self.bag_dir / f.path).exists()
        )
        return done + (self._raw.tell() if self._raw is not None else 0)

    # ------------------------------------------------------------------ metadata
    def _bag_info(self) -> dict[str, Any]:
        return bag_info(
            topics=[(self.topics[n], self.counts[n]) for n in self.topics],
            files=[(f.path, f.message_count, f.start, f.end) for f in self.files],
            custom_data=self.custom_data,
        )

    def _bag_info_yaml(self) -> str:
        return dump_yaml(self._bag_info()).rstrip("\n")

    def _write_metadata_yaml(self) -> None:
        write_metadata_yaml(self.bag_dir, self._bag_info())


# ---------------------------------------------------------------------- metadata.yaml
class _IndentedDumper(yaml.SafeDumper):
    """Indents list items under their key, as yaml-cpp (rosbag2) does; same YAML either way."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)


def dump_yaml(data: Any) -> str:
    return yaml.dump(
        data, Dumper=_IndentedDumper, sort_keys=False, default_flow_style=False, allow_unicode=True
    )


def bag_info(
    topics: Iterable[tuple[TopicInfo, int]],
    files: Iterable[tuple[str, int, int | None, int | None]],
    custom_data: dict[str, str] | None = None,
) -> dict[str, Any]:
    """rosbag2_bagfile_information (version 9) from per-topic counts and (path, count, start, end) per file."""
    files = list(files)
    starts = [s for _, _, s, _ in files if s is not None]
    ends = [e for _, _, _, e in files if e is not None]
    start = min(starts) if starts else 0
    duration = (max(ends) - start) if ends else 0
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": int(duration)},
        "starting_time": {"nanoseconds_since_epoch": int(start)},
        "message_count": int(sum(c for _, c, _, _ in files)),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.type_name,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": list(t.offered_qos_profiles),
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": int(count),
            }
            for t, count in topics
        ],
        "compression_format": "",  # zstd is inside the MCAP chunks, not rosbag2 file/message compression
        "compression_mode": "",
        "relative_file_paths": [p for p, _, _, _ in files],
        "files": [
            {
                "path": p,
                "starting_time": {"nanoseconds_since_epoch": int(s or 0)},
                "duration": {"nanoseconds": int((e - s) if s is not None and e is not None else 0)},
                "message_count": int(c),
            }
            for p, c, s, e in files
        ],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ROS_DISTRO,
    }


def dump_metadata_yaml(info: dict[str, Any]) -> str:
    return dump_yaml({"rosbag2_bagfile_information": info})


def write_metadata_yaml(bag_dir: Path, info: dict[str, Any]) -> None:
    """metadata.yaml, replaced atomically (a crash never leaves half a file)."""
    tmp = bag_dir / (METADATA_FILE + ".tmp")
    tmp.write_text(dump_metadata_yaml(info), encoding="utf-8")
    os.replace(tmp, bag_dir / METADATA_FILE)


def read_metadata(bag_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The rosbag2_bagfile_information mapping of a bag's metadata.yaml (BagError if absent/malformed)."""
    path = Path(bag_dir) / METADATA_FILE
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BagError(
            f"{path} is missing (an unfinished bag? run python -m uav_duel_sim.bag.recover)"
        ) from None
    except yaml.YAMLError as e:
        raise BagError(f"{path} is not YAML: {e}") from None
    info = data.get("rosbag2_bagfile_information") if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{path} has no rosbag2_bagfile_information mapping")
    return info


# ---------------------------------------------------------------------- reading
@dataclass
class RawMessage:
    topic: str
    type_name: str
    data: bytes
    log_time: int
    publish_time: int
    sequence: int


def bag_files(bag: str | os.PathLike[str]) -> list[Path]:
    """The MCAP files of a bag directory in order (metadata.yaml's list, else *.mcap by index), or one file."""
    path = Path(bag)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise BagError(f"{path} is neither a bag directory nor an MCAP file")
    if (path / METADATA_FILE).exists():
        files = [path / p for p in read_metadata(path).get("relative_file_paths", [])]
        missing = [str(f) for f in files if not f.exists()]
        if missing:
            raise BagError(f"files listed in {path / METADATA_FILE} are missing: {missing}")
        # A recorder killed after a split leaves metadata.yaml of the last split: the files after it are
        # unlisted (and the last one unfinished). Reading only the listed ones would drop them silently.
        unlisted = sorted(p.name for p in set(path.glob("*.mcap")) - set(files))
        if unlisted:
            raise BagError(
                f"{path} holds .mcap files that {METADATA_FILE} does not list ({unlisted}): the recording "
                f"did not finish; recover it with: python -m uav_duel_sim.bag.recover {path}"
            )
        return files

    def index(p: Path) -> tuple[int, str]:
        tail = p.stem.rsplit("_", 1)[-1]
        return (int(tail) if tail.isdigit() else 1 << 30, p.name)

    files = sorted(path.glob("*.mcap"), key=index)
    if not files:
        raise BagError(f"{path} holds no .mcap file")
    return files


def _open_reader(path: Path, fh: Any) -> Any:
    try:
        reader = make_reader(fh)  # raises for a file that is no MCAP at all (bad magic)
        reader.get_summary()
    except Exception as e:  # an unfinished file has no footer/summary
        raise BagError(
            f"{path} is not a finished MCAP file ({e}); recover it with: python -m uav_duel_sim.bag.recover "
            f"{path.parent}"
        ) from None
    return reader


def bag_topics(bag: str | os.PathLike[str]) -> dict[str, TopicInfo]:
    """Topic name -> TopicInfo from the channels and schemas of every file of the bag."""
    out: dict[str, TopicInfo] = {}
    for path in bag_files(bag):
        with open(path, "rb") as fh:
            summary = _open_reader(path, fh).get_summary()
            if summary is None:
                continue
            for ch in summary.channels.values():
                schema = summary.schemas.get(ch.schema_id)
                if ch.topic in out or schema is None:
                    continue
                out[ch.topic] = TopicInfo(
                    name=ch.topic,
                    type_name=schema.name,
                    offered_qos_profiles=parse_qos_profiles(ch.metadata.get("offered_qos_profiles", "")),
                    type_description_hash=ch.metadata.get("topic_type_hash", ""),
                    serialization_format=ch.message_encoding,
                )
    return out


def iter_raw_messages(
    bag: str | os.PathLike[str],
    topics: Iterable[str] | None = None,
    log_time_order: bool = True,
    start_time: int | None = None,
    end_time: int | None = None,
) -> Iterator[RawMessage]:
    """Every message of the bag (file after file, each in log-time order), optionally only some topics
    and only log times in [start_time, end_time) (ns; read through the chunk index, so cheap)."""
    wanted = set(topics) if topics is not None else None
    for path in bag_files(bag):
        with open(path, "rb") as fh:
            reader = _open_reader(path, fh)
            for schema, channel, msg in reader.iter_messages(
                topics=sorted(wanted) if wanted is not None else None,
                log_time_order=log_time_order,
                starting_at=start_time,
                ending_before=end_time,
            ):
                yield RawMessage(
                    topic=channel.topic,
                    type_name=schema.name if schema is not None else "",
                    data=msg.data,
                    log_time=msg.log_time,
                    publish_time=msg.publish_time,
                    sequence=msg.sequence,
                )
