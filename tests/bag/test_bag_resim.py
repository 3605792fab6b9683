"""Re-simulation: a bag's actions fed through the core from its first state reproduce its states exactly,
and any change to a recorded state, action or reward is reported where it first shows."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import fake_stream, reference_episodes
from rclpy.serialization import serialize_message

from support.ros_procs import executable
from uav_duel_sim import convert, ros_topics
from uav_duel_sim.bag.mcap_bag import BagWriter, TopicInfo, read_metadata
from uav_duel_sim.bag.resim import main as resim_main
from uav_duel_sim.bag.resim import resimulate


def write_bag(bag: Path, stream: list[tuple[str, object]], custom: dict[str, str] | None = None) -> None:
    with BagWriter(bag, custom_data=custom) as w:
        for k, (topic, msg) in enumerate(stream):
            type_name = f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}"
            w.add_topic(TopicInfo(topic, type_name))
            w.write(topic, serialize_message(msg), log_time=10**18 + k * 1000)


def test_a_faithful_bag_reproduces_bit_for_bit(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    stream = fake_stream(2, seed=2, namespace="/a1")
    # Faithful to the spec, not only to the core that resim shares with the fake arena: every recorded
    # state and result is what the naive oracle gives for the recorded actions.
    truth = reference_episodes(stream)
    n_states = 0
    for topic, msg in stream:
        if topic == "/a1/arena/state":
            st, ref = convert.state_from_msg(msg), truth[msg.episode]["states"][msg.step]
            np.testing.assert_allclose(st.pos, ref.pos, atol=1e-9)
            np.testing.assert_allclose(np.cos(st.yaw - np.asarray(ref.yaw)), 1.0, atol=1e-12)
            np.testing.assert_allclose(st.speed, ref.speed, atol=1e-6)  # float32 on the wire
            assert st.cooldown.tolist() == ref.cooldown
            n_states += 1
        elif topic == "/a1/episode_result":
            t = truth[msg.episode]
            np.testing.assert_allclose(msg.returns, t["returns"], atol=1e-4)
            assert (list(msg.hits), list(msg.misses), list(msg.times_hit)) == (
                t["hits"],
                t["misses"],
                t["times_hit"],
            )
            assert ("red", "blue", "draw")[msg.winner] == t["winner"]
    assert n_states == 2 * 101
    write_bag(tmp_path / "ok", stream)
    checks = resimulate(tmp_path / "ok")
    assert [(c.arena, c.episode, c.status, c.steps_checked) for c in checks] == [
        ("/a1", e, "ok", 100) for e in range(2)
    ]
    caplog.set_level("INFO")
    assert resim_main([str(tmp_path / "ok"), "--json", str(tmp_path / "r.json")]) == 0
    assert "2 ok" in caplog.text and (tmp_path / "r.json").exists()


def test_a_changed_state_is_the_first_divergence(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    stream = fake_stream(2, seed=2)
    for topic, msg in stream:
        if topic == "/arena/state" and msg.episode == 1 and msg.step == 40:
            msg.uavs[2].pose.x = np.nextafter(msg.uavs[2].pose.x, 2.0)  # one ulp: float64 is compared bitwise
    write_bag(tmp_path / "bad", stream)
    checks = resimulate(tmp_path / "bad")
    assert [c.status for c in checks] == ["ok", "diverged"]
    d = checks[1].divergence
    assert (d.episode, d.step, d.uav, d.field) == (1, 40, "adv3", "pose.x")
    assert d.recorded == np.nextafter(d.simulated, 2.0)
    assert resim_main([str(tmp_path / "bad")]) == 1
    assert "DIVERGED arena / episode 1 step 40 uav adv3: pose.x" in caplog.text


def test_a_changed_action_or_reward_is_caught(tmp_path: Path) -> None:
    stream = fake_stream(2, seed=3)
    batches = [m for t, m in stream if t == "/transitions" and m.episode == 0]
    b = batches[10]
    acts = bytearray(b.actions)
    acts[0] = (acts[0] + 1) % 6  # adv1 at step 10 did something else than what the states show
    b.actions = bytes(acts)
    rewards = [m for t, m in stream if t == "/transitions" and m.episode == 1][5]
    rewards.rewards[4] = rewards.rewards[4] + 0.5
    write_bag(tmp_path / "bad", stream)
    c0, c1 = resimulate(tmp_path / "bad")
    assert c0.status == "diverged" and c0.divergence.step in (10, 11) and c0.divergence.uav == "adv1"
    assert (c1.divergence.step, c1.divergence.uav, c1.divergence.field) == (5, "agt2", "transition.reward")


def test_without_transitions_the_uav_actions_are_used_and_partial_episodes_skipped(tmp_path: Path) -> None:
    stream = [(t, m) for t, m in fake_stream(2, seed=4) if t != "/transitions"]
    # The recording of episode 0 starts at step 10 (a recorder started mid-episode).
    stream = [
        (t, m) for t, m in stream if not (getattr(m, "episode", 1) == 0 and getattr(m, "step", 99) < 10)
    ]
    write_bag(tmp_path / "b", stream)
    c0, c1 = resimulate(tmp_path / "b")
    assert c0.status == "skipped" and "step 10" in c0.reason
    assert c1.status == "ok" and c1.steps_checked == 100


def test_params_come_from_a_file_or_the_bag(tmp_path: Path) -> None:
    write_bag(tmp_path / "b", fake_stream(1, seed=1), custom={"arena_params:/": '{"reward_base": -0.004}'})
    assert read_metadata(tmp_path / "b")["custom_data"]["arena_params:/"]
    # The bag says reward_base=-0.004 but the fake arena flew the defaults: the first reward differs.
    assert resim_main([str(tmp_path / "b")]) == 1
    (tmp_path / "p.yaml").write_text("arena:\n  reward_base: -0.003\n")
    assert resim_main([str(tmp_path / "b"), "--params", str(tmp_path / "p.yaml")]) == 0
    (tmp_path / "bad.yaml").write_text("arena:\n  r_hitt: 0.15\n")
    assert resim_main([str(tmp_path / "b"), "--params", str(tmp_path / "bad.yaml")]) == 2
    assert resim_main([str(tmp_path / "missing")]) == 2


def test_installed_resim_entry_point(tmp_path: Path) -> None:
    write_bag(tmp_path / "b", fake_stream(1, seed=1))
    out = subprocess.run(
        [str(executable("uav_duel_sim", "resim")), str(tmp_path / "b")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    assert "1 ok" in out.stderr + out.stdout


def test_arena_topic_helper() -> None:
    assert ros_topics.arena_topic("", "arena/state") == "/arena/state"
    assert ros_topics.arena_topic("/a1/", "arena/state") == "/a1/arena/state"
