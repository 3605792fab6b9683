"""Recover a bag whose recorder died without closing it (``kill -9``, power loss, out of memory).

An unfinished MCAP file has no summary, no footer and possibly half a chunk at its end, and its bag has a
stale or no metadata.yaml. What the recorder handed to the OS is complete records (the file is
unbuffered and flushed at every episode end), so this reads each file from the start record by record
(mcap's streaming reader, not the index), keeps every schema, channel and every message of every
complete chunk, and stops at the first record that is cut off or fails its CRC. It writes a clean,
indexed file in place of the unfinished one (the original is kept as ``NAME.mcap.unfinished``) and a
fresh metadata.yaml for the whole bag.

    python -m uav_duel_sim.bag.recover BAG_DIR        # prints what it recovered; exit 1 if nothing
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mcap
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from .mcap_bag import (
    PROFILE,
    BagError,
    TopicInfo,
    bag_files,
    bag_info,
    dump_yaml,
    read_metadata,
    write_metadata_yaml,
)
from .schema import parse_qos_profiles

__all__ = ["FileReport", "is_finished", "main", "recover_bag", "recover_file"]

log = logging.getLogger(__name__)


@dataclass
class FileReport:
    path: str
    status: str  # "intact" (had a summary), "recovered" (rebuilt from its complete records), "empty"
    messages: int = 0
    lost_bytes: int = 0  # bytes after the last complete record (the chunk being filled when it died)
    error: str = ""
    counts: dict[str, int] = field(default_factory=dict)
    start: int | None = None
    end: int | None = None
    topics: list[TopicInfo] = field(default_factory=list)


def is_finished(path: Path) -> bool:
    """True if the file ends with a footer and a readable summary."""
    try:
        with open(path, "rb") as fh:
            make_reader(fh).get_summary()
        return True
    except Exception:
        return False


def _topic(channel: Channel, schema: Schema | None) -> TopicInfo:
    return TopicInfo(
        name=channel.topic,
        type_name=schema.name if schema is not None else "",
        offered_qos_profiles=parse_qos_profiles(channel.metadata.get("offered_qos_profiles", "")),
        type_description_hash=channel.metadata.get("topic_type_hash", "") or "-",
        serialization_format=channel.message_encoding,
    )


def _intact_report(path: Path) -> FileReport:
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    rep = FileReport(path=path.name, status="intact")
    if summary is None:
        return rep
    stats = summary.statistics
    for cid, ch in summary.channels.items():
        rep.topics.append(_topic(ch, summary.schemas.get(ch.schema_id)))
        rep.counts[ch.topic] = rep.counts.get(ch.topic, 0) + (
            stats.channel_message_counts.get(cid, 0) if stats else 0
        )
    if stats is not None and stats.message_count:
        rep.messages, rep.start, rep.end = (
            stats.message_count,
            stats.message_start_time,
            stats.message_end_time,
        )
    return rep


def _copy_records(src: Path, writer: Writer | None) -> FileReport:
    """Read `src` record by record up to its first broken one; copy schemas, channels and messages
    into `writer` (None: only count them)."""
    rep = FileReport(path=src.name, status="recovered")
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    new_schema: dict[int, int] = {}
    new_channel: dict[int, int] = {}

    def channel_id(ch: Channel) -> int:
        if ch.id not in new_channel:
            rep.topics.append(_topic(ch, schemas.get(ch.schema_id)))
            rep.counts.setdefault(ch.topic, 0)
            sid = 0
            if writer is not None and ch.schema_id in schemas:
                if ch.schema_id not in new_schema:
                    s = schemas[ch.schema_id]
                    new_schema[ch.schema_id] = writer.register_schema(s.name, s.encoding, s.data)
                sid = new_schema[ch.schema_id]
            new_channel[ch.id] = (
                writer.register_channel(ch.topic, ch.message_encoding, sid, ch.metadata) if writer else ch.id
            )
        return new_channel[ch.id]

    good_until = 0
    with open(src, "rb") as fh:
        try:
            for record in StreamReader(fh, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    ch = channels.get(record.channel_id)
                    if ch is None:
                        continue  # a message whose channel record was lost cannot be decoded
                    cid = channel_id(ch)
                    if writer is not None:
                        writer.add_message(
                            cid, record.log_time, record.data, record.publish_time, record.sequence
                        )
                    rep.messages += 1
                    rep.counts[ch.topic] += 1
                    rep.start = record.log_time if rep.start is None else min(rep.start, record.log_time)
                    rep.end = record.log_time if rep.end is None else max(rep.end, record.log_time)
                # Metadata: the rosbag2 record is rewritten with the recovered counts.
                good_until = fh.tell()
        except Exception as e:  # the cut-off tail: a short read, a bad CRC, a half-written chunk
            rep.error = f"{type(e).__name__}: {e}"
    for ch in channels.values():  # declared channels without messages are kept (rosbag2 lists them)
        channel_id(ch)
    rep.lost_bytes = max(0, src.stat().st_size - good_until)
    return rep


def recover_file(src: Path, dst: Path, serialized_metadata: str = "") -> FileReport:
    """Copy every readable record of the unfinished MCAP `src` into a clean, indexed new file `dst`."""
    with open(dst, "xb") as out:
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library=f"uav_duel_sim.bag.recover (mcap-python {mcap.__version__})")
        rep = _copy_records(src, writer)
        if serialized_metadata:
            writer.add_metadata("rosbag2", {"serialized_metadata": serialized_metadata})
        writer.finish()
    return rep


def recover_bag(bag_dir: str | os.PathLike[str]) -> list[FileReport]:
    """Make every file of `bag_dir` a finished MCAP and rewrite metadata.yaml; returns one report per file.

    Finished files are left as they are. An unfinished one is scanned first (to count what it holds, for
    the bag's metadata), then copied into a clean file that replaces it; the original is kept beside it.
    """
    bag = Path(bag_dir)
    if not bag.is_dir():
        raise BagError(f"{bag} is not a bag directory")
    try:
        custom = dict(read_metadata(bag).get("custom_data") or {})
    except BagError:
        custom = {}
    reports: list[FileReport] = []
    unfinished: list[Path] = []
    for path in bag_files_unchecked(bag):
        if path.stat().st_size == 0:
            reports.append(FileReport(path=path.name, status="empty", error="file is empty"))
        elif is_finished(path):
            reports.append(_intact_report(path))
        else:
            reports.append(_copy_records(path, None))
            unfinished.append(path)
    kept = [r for r in reports if r.status != "empty"]
    custom["recovered_by"] = "uav_duel_sim.bag.recover"
    info = _bag_info(kept, custom)
    record = dump_yaml(info).rstrip("\n")
    for path in unfinished:
        tmp = path.with_name(path.name + ".recovering")
        tmp.unlink(missing_ok=True)
        recover_file(path, tmp, record)
        os.replace(path, path.with_name(path.name + ".unfinished"))
        os.replace(tmp, path)
    for r in reports:
        if r.status == "empty":
            (bag / r.path).unlink()
    write_metadata_yaml(bag, info)
    return reports


def bag_files_unchecked(bag: Path) -> list[Path]:
    """The .mcap files of the directory in index order (metadata.yaml may be missing or stale here)."""

    def index(p: Path) -> tuple[int, str]:
        tail = p.stem.rsplit("_", 1)[-1]
        return (int(tail) if tail.isdigit() else 1 << 30, p.name)

    files = sorted(bag.glob("*.mcap"), key=index)
    if not files:
        try:
            files = bag_files(bag)
        except BagError:
            files = []
    if not files:
        raise BagError(f"{bag} holds no .mcap file to recover")
    return files


def _bag_info(reports: list[FileReport], custom: dict[str, str]) -> dict[str, Any]:
    topics: dict[str, TopicInfo] = {}
    counts: dict[str, int] = {}
    for r in reports:
        for t in r.topics:
            topics.setdefault(t.name, t)
        for name, c in r.counts.items():
            counts[name] = counts.get(name, 0) + c
    return bag_info(
        topics=[(t, counts.get(n, 0)) for n, t in topics.items()],
        files=[(r.path, r.messages, r.start, r.end) for r in reports],
        custom_data=custom,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", help="bag directory (holds the .mcap files)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        reports = recover_bag(args.bag)
    except BagError as e:
        log.error("recover: %s", e)
        return 2
    total = 0
    for r in reports:
        total += r.messages
        if r.status == "recovered":
            log.info(
                "%s: recovered %d messages; %d bytes at the end were unreadable (%s); original kept as %s.unfinished",
                r.path, r.messages, r.lost_bytes, r.error or "clean end", r.path,
            )  # fmt: skip
        else:
            log.info("%s: %s, %d messages", r.path, r.status, r.messages)
    log.info("%s: %d messages in %d file(s); metadata.yaml rewritten", args.bag, total, len(reports))
    return 0 if total > 0 else 1


if __name__ == "__main__":
    sys.exit(main())
