"""The recorder node over DDS: a fake arena publishes at full speed, the recorder records it all.

Each test starts the installed `recorder` executable and the fake arena (tests/bag/fake_arena.py: the
core stepped with random actions on the real topics with ros_topics' QoS), then reads the bag back with
rosbags (types from the bag only) and mcap's ROS 2 decoder and compares it with what was published.
"""

from __future__ import annotations

import json
import signal
import time
from collections import Counter
from pathlib import Path

import pytest
from bag_helpers import fake_stream, norm
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader

from support.ros_procs import Proc, RosProcesses, ros_context, wait_for
from uav_duel_sim import ros_topics
from uav_duel_sim.bag.mcap_bag import BagError, bag_files, bag_topics, iter_raw_messages, read_metadata
from uav_duel_sim.bag.recover import recover_bag
from uav_duel_sim.bag.schema import message_class, type_description_hash

pytestmark = pytest.mark.ros

FAKE = str(Path(__file__).with_name("fake_arena.py"))
LOCKSTEP_AGENT = Path(__file__).resolve().parents[1] / "support" / "lockstep_agent.py"
# Steps per second of the fake arena ("0": unpaced, faster than any lockstep loop, which waits for its
# agents every step). Nothing may be lost then: the state/action writers keep 1000 samples
# (ros_topics.STATE_WRITER_QOS, ACTION_QOS) and the recorder's readers keep all.
LOCKSTEP_RATE = "0"


def start_recorder(ros: RosProcesses, bag: Path, *params: str) -> Proc:
    args = ["--ros-args", "-p", f"output:={bag}"]
    for p in params:
        args += ["-p", p]
    rec = ros.run("uav_duel_sim", "recorder", *args)
    wait_for(lambda: "recording" in rec.output() or not rec.alive(), 30, "the recorder to start")
    assert rec.alive(), rec.output()
    return rec


def run_fake(ros: RosProcesses, tmp_path: Path, episodes: int, *args: str, rate: str = LOCKSTEP_RATE) -> dict:
    """The fake arena's run, started once the recorder's readers matched each of its writers."""
    summary = tmp_path / f"fake-{len(ros.procs)}.json"
    go = tmp_path / f"fake-{len(ros.procs)}.go"
    fake = ros.python(
        FAKE,
        "--episodes",
        str(episodes),
        "--summary",
        str(summary),
        "--rate",
        rate,
        "--go-file",
        str(go),
        *args,
        name="fake_arena",
    )
    wait_for(
        lambda: "fake_arena: matched" in fake.output() or not fake.alive(), 60, "the fake arena's writers"
    )
    assert fake.alive(), fake.output()
    line = next(ln for ln in fake.output().splitlines() if ln.startswith("fake_arena: matched "))
    writers: dict[str, int] = json.loads(line.removeprefix("fake_arena: matched "))

    def matched(c: dict[str, int]) -> bool:
        recorded = {t: n for t, n in writers.items() if f"publishers:{t}" in c}
        # the state and the actions are recorded whatever the parameters (an empty check would hold)
        assert {t for t in writers if t.endswith(("/state", "/actions"))} <= set(recorded), (c, writers)
        return all(c[f"publishers:{t}"] >= n for t, n in recorded.items())

    recorder_status(ros.domain_id, matched, timeout=60)
    go.touch()
    assert fake.popen.wait(120) == 0, fake.output()
    data = json.loads(summary.read_text())
    assert not data["unmatched"], fake.output()
    assert data["rate"] == float(rate), data  # the fake was paced as asked
    return data


def recorder_status(domain_id: int, until, timeout: float = 30.0) -> dict[str, int]:  # type: ignore[no-untyped-def]
    """Counters of the recorder's NodeStatus, once `until(counters)` holds."""
    import rclpy

    from uav_duel_msgs.msg import NodeStatus

    last: dict[str, int] = {}
    with ros_context(domain_id) as ctx:
        node = rclpy.create_node("status_probe", context=ctx)

        def on_status(msg: NodeStatus) -> None:
            last.clear()
            last.update(zip(msg.counter_names, msg.counter_values, strict=True))

        node.create_subscription(
            NodeStatus, "/" + ros_topics.RECORDER_STATUS_TOPIC, on_status, ros_topics.STATUS_QOS
        )
        ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + timeout
        while not (last and until(last)) and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.1)
        node.destroy_node()
    assert last and until(last), f"recorder status never got there: {last}"
    return dict(last)


def test_records_every_message_at_full_rate_and_third_party_readers_agree(
    ros: RosProcesses, tmp_path: Path
) -> None:
    bag = tmp_path / "full"
    rec = start_recorder(ros, bag)
    sent = run_fake(ros, tmp_path, episodes=2)
    assert rec.stop() == 0  # SIGINT: drain, close
    log = rec.output()
    info = read_metadata(bag)
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    # /clock is best effort (as rclpy's time source reads it): the one topic allowed to lose messages.
    lossy = "/clock"
    assert {k: v for k, v in counts.items() if k != lossy} == {
        k: v for k, v in sent["counts"].items() if k != lossy
    }
    assert counts[lossy] <= sent["counts"][lossy]
    total = info["message_count"]
    assert total == sum(counts.values())
    assert f"wrote {total} of {total} received" in log, log

    # What the fake arena published, field for field and in publication order per topic. (Not byte for
    # byte: CDR alignment padding is not initialised by every serialiser, so equal messages can differ
    # in their padding bytes.)
    msgs: dict[str, list] = {}
    for topic, msg in fake_stream(2, seed=1):
        msgs.setdefault(topic, []).append(msg)
    if counts[lossy] < sent["counts"][lossy]:  # compare the clock ticks that arrived
        got_clock = {
            (m.clock.sec, m.clock.nanosec)
            for m in (
                deserialize_message(r.data, message_class(r.type_name))
                for r in iter_raw_messages(bag, [lossy])
            )
        }
        msgs[lossy] = [m for m in msgs[lossy] if (m.clock.sec, m.clock.nanosec) in got_clock]
    got: dict[str, list] = {}
    for r in iter_raw_messages(bag):
        got.setdefault(r.topic, []).append(norm(deserialize_message(r.data, message_class(r.type_name))))
    # (The sent messages go through CDR too, which rounds their float32 fields.)
    expected = {
        t: [norm(deserialize_message(serialize_message(m), type(m))) for m in ms] for t, ms in msgs.items()
    }
    # Six agents' publishers share /actions: DDS orders each writer's samples, not the six among themselves.
    key = lambda a: (a["episode"], a["step"], a["name"])  # noqa: E731
    assert sorted(got.pop("/actions"), key=key) == sorted(expected["/actions"], key=key)
    assert got == {t: v for t, v in expected.items() if t != "/actions"}

    # rosbags: types only from the bag's schemas (AnyReader also checks every topic_type_hash).
    with AnyReader([bag]) as reader:
        decoded: dict[str, list] = {}
        for c, _, raw in reader.messages():
            decoded.setdefault(c.topic, []).append(norm(reader.deserialize(raw, c.msgtype)))
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert sorted(decoded.pop("/actions"), key=key) == sorted(expected.pop("/actions"), key=key)
    assert decoded == expected
    state_qos = qos["/arena/state"][0]
    assert state_qos.reliability.name == "RELIABLE" and state_qos.durability.name == "VOLATILE"
    assert qos["/clock"][0].reliability.name == "BEST_EFFORT"

    # mcap + the ROS 2 decoder: every message decodes; channel metadata as rosbag2 records it.
    n = 0
    for path in bag_files(bag):
        with open(path, "rb") as fh:
            for sch, ch, _, dec in make_reader(
                fh, decoder_factories=[DecoderFactory()]
            ).iter_decoded_messages():
                n += 1
                assert dec is not None and sch.encoding == "ros2msg"
                assert ch.metadata["topic_type_hash"] == type_description_hash(sch.name)
                assert "reliability:" in ch.metadata["offered_qos_profiles"]
    assert n == total
    for t in bag_topics(bag).values():  # offers as discovery reports them: no history
        assert t.offered_qos_profiles and t.offered_qos_profiles[0]["history"] in ("unknown", "keep_last")


def test_namespaces_splits_by_episode_and_sigterm(ros: RosProcesses, tmp_path: Path) -> None:
    bag = tmp_path / "split"
    rec = start_recorder(ros, bag, "arena_namespaces:=[/a1]", "split_episodes:=1")
    # Paced: exact episode splits need the recorder within reorder_window (2 s) of the newest message
    # on every topic, which an unpaced burst on a loaded machine does not grant.
    sent = run_fake(ros, tmp_path, 2, "--namespace", "/a1", rate="200")
    rec.signal(signal.SIGTERM)
    assert rec.popen.wait(30) == 0, rec.output()
    info = read_metadata(bag)
    assert info["relative_file_paths"] == ["split_0.mcap", "split_1.mcap", "split_2.mcap"]
    topics = {t["topic_metadata"]["name"] for t in info["topics_with_message_count"]}
    assert topics and all(t.startswith(("/a1/", "/learner/")) for t in topics)
    per_file = []
    for path in bag_files(bag):
        per_file.append(Counter(r.topic for r in iter_raw_messages(path)))
    assert [c["/a1/episode_result"] for c in per_file] == [1, 1, 0]
    assert [c["/a1/arena/state"] for c in per_file] == [101, 101, 0]  # split after the episode's last state
    total = sum(per_file, Counter())
    assert total.pop("/a1/clock") <= sent["counts"]["/a1/clock"]  # best effort
    assert total == Counter({k: v for k, v in sent["counts"].items() if k != "/a1/clock"})
    assert [f["message_count"] for f in info["files"]] == [sum(c.values()) for c in per_file]


def test_bag_of_a_killed_recorder_is_recovered(ros: RosProcesses, tmp_path: Path) -> None:
    bag = tmp_path / "killed"
    rec = start_recorder(ros, bag, "flush_period:=0.2", "status_period:=0.2")
    sent = run_fake(ros, tmp_path, 2)
    lossless = {k: v for k, v in sent["counts"].items() if k != "/clock"}  # /clock is best effort
    status = recorder_status(
        ros.domain_id,
        lambda c: c["flushed"] == c["received"] and all(c[f"received:{k}"] == v for k, v in lossless.items()),
    )
    total = status["received"]
    rec.kill9()
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(BagError, match="recover"):
        list(iter_raw_messages(bag))
    (report,) = recover_bag(bag)
    assert report.status == "recovered" and report.messages == total
    with AnyReader([bag]) as reader:
        got = Counter(c.topic for c, _, _ in reader.messages())
    assert got.pop("/clock") == status["received:/clock"]
    assert got == Counter(lossless)


def test_records_a_real_arena_that_resim_reproduces(ros: RosProcesses, tmp_path: Path) -> None:
    """The arena node in lockstep at full rate with an agent process flying adv1 (the arena's pilots fly
    the others), with non-default parameters that resim must pick up from the bag."""
    from uav_duel_msgs.msg import ArenaState, NodeStatus
    from uav_duel_sim.bag.analyze import main as analyze_main
    from uav_duel_sim.bag.resim import main as resim_main

    bag = tmp_path / "arena"
    rec = start_recorder(ros, bag, "record_uav_states:=true", "record_markers:=true")
    names = ["adv1", "adv2", "adv3", "agt1", "agt2", "agt3"]
    # Discovery between the agent's action publisher and the recorder (not the arena's concern), both
    # ways: the agent's writer matched the recorder's reader ("flying"), and the recorder's reader the
    # agent's writer (its status counts the publishers it matched).
    agent = ros.python(
        str(LOCKSTEP_AGENT), "adv1", "--pilot", "scripted", "--wait-subscribers", "1", name="agent"
    )
    wait_for(lambda: "flying" in agent.output() or not agent.alive(), 60, "the agent to match the recorder")
    assert agent.alive(), agent.output()
    recorder_status(ros.domain_id, lambda c: c["publishers:/actions"] >= 1, timeout=60)
    arena = ros.run(
        "uav_duel_sim", "arena", "--ros-args", "-p", "episodes:=3", "-p", "seed:=7", "-p", "red_pilot:=scripted",
        "-p", "blue_pilot:=random", "-p", "pilot.adv1:=agent", "-p", "start_min_subscribers:=3",
        "-p", "reward_base:=-0.004", "-p", "omega_mode:=per_step",
        # a loaded machine's recorder can be seconds behind: the arena waits for its acks before exiting,
        # else the last episode's samples die with the writer (seen in a suite run: 257 of 303 states)
        "-p", "exit_ack_wait_s:=30.0",
    )  # fmt: skip
    # The arena starts at its third arena/state subscriber: this test's, added once the recorder has the
    # arena's parameters (a 1.5 s run is shorter than service discovery can take on a loaded machine).
    wait_for(
        lambda: "stored the ArenaParams" in rec.output() or not arena.alive(), 60, "the arena's parameters"
    )
    import rclpy

    with ros_context(ros.domain_id) as ctx:
        gate = rclpy.create_node("start_gate", context=ctx)
        gate.create_subscription(
            ArenaState, "/" + ros_topics.ARENA_STATE_TOPIC, lambda _m: None, ros_topics.STATE_QOS
        )
        ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
        ex.add_node(gate)
        deadline = time.monotonic() + 120
        while arena.alive() and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.1)
        gate.destroy_node()
    assert arena.popen.wait(10) == 0, arena.output()
    # The arena's last messages can be in flight when it exits: wait until the recorder has every episode
    # result, every state (each UAV's as many as the arena's) and every action of the 300 steps.
    recorder_status(
        ros.domain_id,
        lambda c: c["received:/episode_result"] == 3 and c["received:/arena/state"] >= 303
        and c["received:/actions"] >= 300
        and all(c[f"received:/uav/{n}/state"] == c["received:/arena/state"] for n in names),
        timeout=60,
    )  # fmt: skip
    assert rec.stop() == 0
    counts = Counter(r.topic for r in iter_raw_messages(bag))
    assert "played 3 episodes: 300 steps" in arena.output()
    # Every state of every episode, step 0 to t_max, once - plus the arena's re-sends, if any.
    steps = Counter(
        (m.episode, m.step)
        for m in (deserialize_message(r.data, ArenaState) for r in iter_raw_messages(bag, ["/arena/state"]))
    )
    assert set(steps) == {(e, t) for e in range(3) for t in range(101)}
    last = [deserialize_message(r.data, NodeStatus) for r in iter_raw_messages(bag, ["/arena/status"])][-1]
    c = dict(zip(last.counter_names, last.counter_values, strict=True))
    # (The arena's very last NodeStatus can be lost when it exits: the re-sends it counts are a floor.)
    assert counts["/arena/state"] - 303 >= c["states_resent"]
    states = counts["/arena/state"]
    assert all(counts[f"/uav/{n}/state"] == states for n in names)
    agent.stop()
    answered = int(agent.output().split("answered ")[1].split()[0])
    # Every action the agent sent is in the bag (a re-sent state is answered again).
    assert answered == 300 and counts["/actions"] >= answered
    assert counts["/episode_result"] == 3 and counts["/transitions"] >= c["transition_batches"] >= 2
    assert counts["/arena/markers"] >= 1 and counts["/clock"] >= 1
    assert f"wrote {sum(counts.values())} of {sum(counts.values())} received" in rec.output()
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == sum(counts.values())
    # The recorder asked the arena for its parameters: resim uses them (reward_base is not the default).
    stored = json.loads(read_metadata(bag)["custom_data"]["arena_params:/"])
    assert stored["reward_base"] == -0.004 and stored["omega_mode"] == "per_step" and stored["t_max"] == 100
    assert resim_main([str(bag)]) == 0
    assert analyze_main([str(bag), "--out", str(tmp_path / "out"), "--no-plots"]) == 0
