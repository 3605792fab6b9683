"""Recording a batched arena (n_envs > 1): nothing lost at its rate, a subset of arenas on request, and the
bag still opens in third-party rosbag2 readers; resim and analyze take its rounds apart per arena."""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import pytest
from bag_helpers import norm
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_bag_recorder import recorder_status, start_recorder

from support.ros_procs import RosProcesses
from uav_duel_sim import convert
from uav_duel_sim.bag import analyze, resim
from uav_duel_sim.bag.mcap_bag import bag_topics, iter_raw_messages
from uav_duel_sim.bag.schema import full_definition_text, message_class, type_description_hash

pytestmark = pytest.mark.ros

N, T_MAX, ROUNDS, STEPS = 64, 30, 4, 10
BATCHED = {
    "/arena/state_batch": "ArenaStateBatch",
    "/rollouts": "RolloutBatch",
    "/episode_result_batch": "EpisodeResultBatch",
}


def run_arena(ros: RosProcesses) -> None:
    """A free-running batched arena (its own pilots): the fastest a batched arena publishes."""
    arena = ros.run(
        "uav_duel_sim", "arena", "--ros-args", "-p", f"n_envs:={N}", "-p", f"episodes:={N * ROUNDS}",
        "-p", f"t_max:={T_MAX}", "-p", f"transition_batch_steps:={STEPS}", "-p", "red_pilot:=scripted",
        "-p", "blue_pilot:=random", "-p", "start_min_subscribers:=1", "-p", "start_min_transition_subscribers:=1",
        "-p", "start_wait_s:=60.0", "-p", "status_period_s:=0.2",
        # A run of a fraction of a second right after discovery: the recorder may match a writer only
        # after its first samples (they are repaired then), so the arena waits for its acks at exit.
        "-p", "exit_ack_wait_s:=20.0",
    )  # fmt: skip
    assert arena.popen.wait(180) == 0, arena.output()


@pytest.mark.parametrize("subset", [None, [3, 17]])
def test_a_batched_arena_is_recorded_whole_and_resimulates_per_arena(
    ros: RosProcesses, tmp_path: Path, subset: list[int] | None
) -> None:
    bag = tmp_path / "bag"
    extra = [] if subset is None else [f"record_envs:={subset}"]
    # (no /clock: best effort, it may lose ticks by design; everything else must arrive)
    rec = start_recorder(
        ros, bag, "flush_period:=0.5", "arena_messages:=batched", "record_clock:=false", *extra
    )
    run_arena(ros)
    recorder_status(ros.domain_id, lambda c: c.get("received:/episode_result_batch") == ROUNDS, 60)
    assert rec.stop() == 0, rec.output()
    assert "LOST" not in rec.output()
    counts = Counter(m.topic for m in iter_raw_messages(bag))
    assert counts["/arena/state_batch"] == ROUNDS * (T_MAX + 1)  # every state of every round
    assert counts["/rollouts"] == ROUNDS * T_MAX // STEPS and counts["/episode_result_batch"] == ROUNDS
    envs = list(range(N)) if subset is None else subset
    for m in iter_raw_messages(bag, ["/rollouts"]):
        r = convert.rollout_from_msg(
            deserialize_message(m.data, message_class("uav_duel_msgs/msg/RolloutBatch"))
        )
        assert r.env_ids.tolist() == envs and r.n_steps == STEPS
    # The bag is a rosbag2 bag of the new types: installed schemas and hashes, readable without our code.
    topics = bag_topics(bag)
    for name, kind in BATCHED.items():
        type_name = f"uav_duel_msgs/msg/{kind}"
        assert topics[name].type_name == type_name
        assert full_definition_text(type_name).startswith("# ")  # the .msg text, comments included
        assert type_description_hash(type_name).startswith("RIHS01_")
    seen = set()
    with AnyReader([bag]) as reader:
        for conn, _t, raw in reader.messages():
            if conn.topic in BATCHED and conn.topic not in seen:
                seen.add(conn.topic)
                ours = deserialize_message(raw, message_class(conn.msgtype))
                assert norm(reader.deserialize(raw, conn.msgtype)) == norm(ours), conn.topic
    assert seen == set(BATCHED)
    # Per arena: every recorded episode re-simulates bit for bit, and is one row of the analysis.
    checks = resim.resimulate(bag)
    assert len(checks) == ROUNDS * len(envs) and {c.status for c in checks} == {"ok"}, [
        str(c.divergence or c.reason) for c in checks if c.status != "ok"
    ]
    assert sorted(c.episode for c in checks) == sorted(r * N + k for r in range(ROUNDS) for k in envs)
    rows, _ = analyze.episode_rows(bag)
    assert [r["episode"] for r in rows] == [r * N + k for r in range(ROUNDS) for k in envs]
    assert all(r["steps"] == T_MAX for r in rows)
