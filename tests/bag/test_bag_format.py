"""The bag format without DDS: what the writer stores is what rosbag2 (Jazzy) stores, and third-party
readers (rosbags with types from the bag only, mcap with the ROS 2 decoder) decode every message."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest
import yaml
from bag_helpers import norm, write_fake_bag
from fake_arena import message_stream, topic_specs
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader

import uav_duel_msgs.msg as m
from support.msg_fill import fill
from uav_duel_sim import ros_topics
from uav_duel_sim.bag import schema
from uav_duel_sim.bag.mcap_bag import BagError, BagWriter, TopicInfo, iter_raw_messages, read_metadata
from uav_duel_sim.bag.qos import profile_dict, qos_from_profile_dict, replay_qos
from uav_duel_sim.bag.recover import main as recover_main
from uav_duel_sim.bag.recover import recover_bag
from uav_duel_sim.core.params import ArenaParams

MSG_DIR = Path(__file__).resolve().parents[2] / "ros2_ws" / "src" / "uav_duel_msgs" / "msg"
OWN_TYPES = sorted(p.stem for p in MSG_DIR.glob("*.msg"))
EXTRA_TYPES = ["rosgraph_msgs/msg/Clock", "visualization_msgs/msg/MarkerArray", "std_msgs/msg/String"]


def test_definition_text_is_rosbag2s_full_text() -> None:
    text = schema.full_definition_text("uav_duel_msgs/msg/ArenaState")
    own = (MSG_DIR / "ArenaState.msg").read_text()
    assert text.startswith(own)
    sections = text[len(own) :].split("\n" + schema.DELIMITER)
    assert sections[0] == ""
    names = [s.split("\n", 1)[0] for s in sections[1:]]
    # Depth first, dependencies of each definition sorted, each type once: rosbag2_cpp's order.
    assert names == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
        "MSG: uav_duel_msgs/UavState",
        "MSG: geometry_msgs/Pose2D",
    ]
    assert sections[3].split("\n", 1)[1] == (MSG_DIR / "UavState.msg").read_text()


def test_type_names_and_errors() -> None:
    assert schema.split_type_name("std_msgs/Header") == ("std_msgs", "msg", "Header")
    with pytest.raises(schema.SchemaError, match="not of the form"):
        schema.split_type_name("Header")
    with pytest.raises(schema.SchemaError, match="not installed"):
        schema.full_definition_text("no_such_pkg/msg/X")
    assert schema.type_description_hash("uav_duel_msgs/msg/UavAction").startswith("RIHS01_")
    with pytest.raises(schema.SchemaError, match=r"YAML|list"):
        schema.parse_qos_profiles("- [unclosed")


@pytest.mark.parametrize("spec", [ros_topics.STATE_QOS, ros_topics.LATCHED_QOS, ros_topics.CLOCK_QOS])
def test_qos_profiles_round_trip(spec) -> None:  # type: ignore[no-untyped-def]
    d = profile_dict(spec)
    assert list(d) == [
        "history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
        "liveliness_lease_duration", "avoid_ros_namespace_conventions",
    ]  # fmt: skip
    assert schema.parse_qos_profiles(schema.dump_qos_profiles([d])) == [d]
    q = qos_from_profile_dict(d)
    assert (q.history, q.depth, q.reliability, q.durability) == (
        spec.history,
        spec.depth,
        spec.reliability,
        spec.durability,
    )


def test_replay_qos_follows_the_recorded_offers() -> None:
    offered = {
        **profile_dict(ros_topics.LATCHED_QOS),
        "history": "unknown",
        "depth": 0,
    }  # as discovery reports it
    q = replay_qos([offered], depth=7)
    assert (q.history, q.depth) == (HistoryPolicy.KEEP_LAST, 7)
    assert (q.reliability, q.durability) == (ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
    mixed = replay_qos([offered, profile_dict(ros_topics.CLOCK_QOS)], depth=7)
    assert (mixed.reliability, mixed.durability) == (ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)


def _every_type_bag(bag: Path) -> dict[str, object]:
    sent: dict[str, object] = {}
    with BagWriter(bag) as w:
        for k, name in enumerate(OWN_TYPES + EXTRA_TYPES):
            type_name = name if "/" in name else f"uav_duel_msgs/msg/{name}"
            msg = fill(schema.message_class(type_name)(), k + 1)
            topic = f"/every/{type_name.rsplit('/', 1)[1]}"
            w.add_topic(TopicInfo(topic, type_name, [profile_dict(ros_topics.STATE_QOS)]))
            w.write(
                topic, serialize_message(msg), log_time=10**18 + k, publish_time=10**18 + k - 1, sequence=k
            )
            sent[topic] = msg
    return sent


def test_every_type_decodes_with_rosbags_using_only_the_bags_schemas(tmp_path: Path) -> None:
    bag = tmp_path / "every"
    sent = _every_type_bag(bag)
    # AnyReader without a default typestore builds every type from the ros2msg schemas in the bag and
    # checks each channel's topic_type_hash against the RIHS01 hash it computes from them.
    with AnyReader([bag]) as reader:
        got = {c.topic: reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()}
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert sorted(got) == sorted(sent)
    for topic, msg in sent.items():
        assert norm(got[topic]) == norm(msg), topic
        assert qos[topic][0].depth == ros_topics.STATE_QOS.depth


def test_every_type_decodes_with_mcap_ros2(tmp_path: Path) -> None:
    bag = tmp_path / "every"
    sent = _every_type_bag(bag)
    with open(bag / "every_0.mcap", "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        got = {}
        for sch, ch, msg, decoded in reader.iter_decoded_messages():
            got[ch.topic] = decoded
            assert sch.encoding == "ros2msg" and ch.message_encoding == "cdr"
            assert ch.metadata["topic_type_hash"] == schema.type_description_hash(sch.name)
            assert yaml.safe_load(ch.metadata["offered_qos_profiles"])[0]["reliability"] == "reliable"
            assert msg.publish_time == msg.log_time - 1
        records = list(reader.iter_metadata())
    assert header.profile == "ros2"
    assert summary is not None and summary.chunk_indexes
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    for topic, msg in sent.items():
        assert norm(got[topic]) == norm(msg), topic
    # The rosbag2 metadata record, as rosbag2_storage_mcap's update_metadata writes it.
    assert [r.name for r in records] == ["rosbag2"]
    inner = yaml.safe_load(records[0].metadata["serialized_metadata"])
    assert inner["version"] == 9 and inner["message_count"] == len(sent) and inner["ros_distro"] == "jazzy"


def test_metadata_yaml_is_version_9_as_jazzy_writes_it(tmp_path: Path) -> None:
    bag = tmp_path / "meta"
    sent = write_fake_bag(bag, episodes=2, seed=3, custom_data={"note": "x"})
    info = read_metadata(bag)
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["ros_distro"] == "jazzy"
    assert info["message_count"] == len(sent)
    assert info["relative_file_paths"] == ["meta_0.mcap"]
    # owner-only: the bag holds every tagged message of the run (a replay source, docs/faults.md)
    assert (bag / "meta_0.mcap").stat().st_mode & 0o777 == 0o600 and bag.stat().st_mode & 0o777 == 0o700
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["custom_data"] == {"note": "x"}
    assert info["files"][0]["path"] == "meta_0.mcap" and info["files"][0]["message_count"] == len(sent)
    assert info["duration"]["nanoseconds"] == (len(sent) - 1) * 100_000
    assert info["starting_time"]["nanoseconds_since_epoch"] == 1_700_000_000_000_000_000
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts == {t: sum(1 for s, _ in sent if s == t) for t, _ in sent}
    for t in info["topics_with_message_count"]:
        md = t["topic_metadata"]
        assert md["serialization_format"] == "cdr"
        assert md["type_description_hash"] == schema.type_description_hash(md["type"])
        assert md["offered_qos_profiles"][0]["reliability"] in ("reliable", "best_effort")
        assert md["offered_qos_profiles"][0]["deadline"] == {"sec": 0, "nsec": 0}


def test_raw_bytes_come_back_unchanged_in_order(tmp_path: Path) -> None:
    sent = write_fake_bag(tmp_path / "raw", episodes=2, seed=5)
    got = [(r.topic, r.data) for r in iter_raw_messages(tmp_path / "raw")]
    assert got == sent
    state = deserialize_message(next(d for t, d in got if t == "/arena/state"), m.ArenaState)
    assert state.step == 0 and len(state.uavs) == 6


def test_split_by_size_lists_every_file(tmp_path: Path) -> None:
    bag = tmp_path / "split"
    sent = write_fake_bag(bag, episodes=3, seed=1, max_bytes=40_000, chunk_size=16_000)
    info = read_metadata(bag)
    files = info["relative_file_paths"]
    assert len(files) >= 3 and files == [f"split_{k}.mcap" for k in range(len(files))]
    assert sum(f["message_count"] for f in info["files"]) == len(sent) == info["message_count"]
    with AnyReader([bag]) as reader:
        assert reader.message_count == len(sent)
        assert [(c.topic, bytes(raw)) for c, _, raw in reader.messages()] == sent


def test_existing_bag_is_not_overwritten(tmp_path: Path) -> None:
    write_fake_bag(tmp_path / "b", episodes=1, seed=1)
    with pytest.raises(BagError, match="not empty"):
        BagWriter(tmp_path / "b")


def _killed_copy(bag: Path, tmp_path: Path) -> tuple[Path, int]:
    """A bag as a kill -9 leaves it: the file as the OS has it mid-recording, plus a torn record."""
    w = BagWriter(bag, chunk_size=8_000)
    w.add_topic(TopicInfo("/s", "uav_duel_msgs/msg/ArenaState"))
    w.add_topic(TopicInfo("/unused", "uav_duel_msgs/msg/UavAction"))
    data = serialize_message(fill(m.ArenaState(), 2))
    for i in range(600):
        w.write("/s", data, log_time=1000 + i)
        if i == 299:
            w.flush()  # the recorder flushes at every episode end
    dead = tmp_path / "dead"
    shutil.copytree(bag, dead)  # what is on disk while the writer still holds a chunk in memory
    with open(dead / f"{bag.name}_0.mcap", "ab") as fh:
        fh.write(b"\x06\x20\x00\x00")  # the first bytes of a chunk record the kill cut short
    w.close()
    return dead, 300


def test_unfinished_bag_is_refused_with_the_way_out(tmp_path: Path) -> None:
    dead, _ = _killed_copy(tmp_path / "live", tmp_path)
    with pytest.raises(BagError, match=r"bag\.recover"):
        list(iter_raw_messages(dead / "live_0.mcap"))


def test_recover_keeps_every_complete_chunk(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    dead, flushed = _killed_copy(tmp_path / "live", tmp_path)
    reports = recover_bag(dead)
    (rep,) = reports
    assert rep.status == "recovered" and rep.error
    # Everything flushed survives, and every chunk the writer completed after it (8 kB chunks).
    assert flushed <= rep.messages < 600
    assert rep.counts == {"/s": rep.messages, "/unused": 0}
    assert (dead / "live_0.mcap.unfinished").exists()
    info = read_metadata(dead)
    assert info["message_count"] == rep.messages and info["custom_data"]["recovered_by"]
    with AnyReader([dead]) as reader:
        assert sum(1 for _ in reader.messages()) == rep.messages
        assert {c.topic for c in reader.connections} == {"/s", "/unused"}
    assert recover_main([str(dead)]) == 0  # a second run finds an intact file
    assert recover_bag(dead)[0].status == "intact"


def test_recover_cli_reports(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    dead, _ = _killed_copy(tmp_path / "live", tmp_path)
    caplog.set_level("INFO")
    assert recover_main([str(dead)]) == 0
    assert "recovered" in caplog.text and "unreadable" in caplog.text
    assert recover_main([str(tmp_path / "nope")]) == 2


def test_a_split_bag_killed_in_its_third_file_is_refused_then_recovered_whole(tmp_path: Path) -> None:
    """The recorder with `max_bytes`/`split_episodes` killed -9 after two splits: metadata.yaml (written at
    each split) lists two files, the third is unfinished. Readers must not take the listed two for the bag;
    recover keeps the finished files, recovers the third and lists all three."""
    specs = topic_specs(ArenaParams().names)
    live = tmp_path / "split"
    w = BagWriter(live, max_bytes=40_000, chunk_size=8_000)
    sent: list[tuple[str, bytes]] = []
    dead, flushed = tmp_path / "dead", 0
    for k, (topic, msg) in enumerate(message_stream(4, 1)):
        full = ros_topics.arena_topic("", topic)
        w.add_topic(TopicInfo(full, specs[topic].type_name, [profile_dict(specs[topic].qos)]))
        data = serialize_message(msg)
        w.write(full, data, log_time=1_700_000_000_000_000_000 + k * 100_000)
        sent.append((full, data))
        if not flushed and len(w.files) == 3 and w.files[-1].message_count == 200:
            w.flush()  # as the recorder does at each episode end: what comes before must survive the kill
            flushed = len(sent)
            shutil.copytree(live, dead)
            with open(dead / "split_2.mcap", "ab") as fh:
                fh.write(b"\x06\x20\x00\x00")  # a chunk record the kill cut short
    w.close()
    assert flushed, "the stream never reached a third file"
    assert read_metadata(dead)["relative_file_paths"] == ["split_0.mcap", "split_1.mcap"]  # stale
    with pytest.raises(BagError, match=r"bag\.recover"):
        list(iter_raw_messages(dead))
    with pytest.raises(BagError, match=r"bag\.recover"):
        list(iter_raw_messages(dead / "split_2.mcap"))
    reports = recover_bag(dead)
    assert [(r.path, r.status) for r in reports] == [
        ("split_0.mcap", "intact"),
        ("split_1.mcap", "intact"),
        ("split_2.mcap", "recovered"),
    ]
    info = read_metadata(dead)
    assert info["relative_file_paths"] == ["split_0.mcap", "split_1.mcap", "split_2.mcap"]
    assert [f["message_count"] for f in info["files"]] == [r.messages for r in reports]
    got = [(r.topic, r.data) for r in iter_raw_messages(dead)]
    # A prefix of what was written: every message before the flush, nothing invented, nothing reordered.
    assert flushed <= len(got) < len(sent) and got == sent[: len(got)] and info["message_count"] == len(got)
    with AnyReader([dead]) as reader:
        assert [(c.topic, bytes(raw)) for c, _, raw in reader.messages()] == got


if __name__ == "__main__":
    sys.exit(pytest.main([__file__]))
