"""The human pilot without ROS: the Twist -> action table, its timing rules, the keyboard on a fake terminal,
the viewer's client-publish rules, and `make play`'s swarm file (docs/play.md)."""

from __future__ import annotations

import json
import os
import pty
import struct
import threading
from pathlib import Path

import pytest
import yaml

from uav_duel_agents.human import HumanPilot, twist_action
from uav_duel_agents.keyboard import KeyCommand, KeyDecoder, read_keys
from uav_duel_agents.swarm import SwarmFileError
from uav_duel_sim import ros_topics
from uav_duel_sim.core.params import Action
from uav_duel_sim.viewer.commands import Bool, ClientCommands, CommandRefused, Twist, command_topics, decode

# (linear.x, angular.z) -> action: the table of uav_duel_agents.human and docs/play.md
TABLE = [
    ((0.0, 1.0), Action.TURN_LEFT),
    ((0.0, -1.0), Action.TURN_RIGHT),
    ((1.0, 0.0), Action.ACCELERATE),
    ((-1.0, 0.0), Action.DECELERATE),
    ((0.0, 0.0), Action.HOLD),
    ((1.0, 0.5), Action.TURN_LEFT),  # turning wins over a speed change
    ((-1.0, -0.5), Action.TURN_RIGHT),
    ((0.05, -0.05), Action.HOLD),  # inside the deadband (0.1)
    ((0.11, 0.0), Action.ACCELERATE),
]


@pytest.mark.parametrize(("twist", "action"), TABLE)
def test_twist_action_table(twist: tuple[float, float], action: Action) -> None:
    assert twist_action(*twist) == action


def test_latest_command_wins_and_goes_stale() -> None:
    p = HumanPilot(timeout_s=0.5)
    assert p.action(0.0) == Action.HOLD  # no command yet
    assert p.on_twist(0.0, 1.0, 0.0, now=1.0)
    assert p.action(1.2) == Action.TURN_LEFT
    p.on_twist(1.0, 0.0, 0.0, now=1.3)  # the latest wins
    assert p.action(1.4) == Action.ACCELERATE
    assert p.action(1.8) == Action.ACCELERATE  # 0.5 s after it came: still fresh
    assert p.action(1.81) == Action.HOLD  # stale: hold
    p.on_twist(0.0, 0.0, 0.0, now=2.0)
    assert p.action(2.1) == Action.HOLD  # a zero Twist is HOLD at once
    assert not p.on_twist(float("nan"), 1.0, 0.0, now=2.2)  # refused, changes nothing
    assert p.action(2.3) == Action.HOLD and p.counts["refused"] == 1 and p.counts["twists"] == 3


def test_fire_is_one_shot_waits_for_the_weapon_and_lapses() -> None:
    p = HumanPilot(timeout_s=0.5)
    p.on_twist(0.0, -1.0, 0.0, now=0.0)
    p.on_fire(True, now=0.1)
    assert p.action(0.2, cooldown=0) == Action.FIRE  # FIRE takes the step
    assert p.action(0.3, cooldown=5) == Action.TURN_RIGHT  # once: the Twist steers again
    p.on_fire(False, now=0.35)  # a false is no press
    assert p.action(0.4) == Action.TURN_RIGHT
    p.on_twist(0.0, 0.0, 1.0, now=1.0)  # linear.z up: teleop_twist_keyboard's "t" fires too
    assert p.action(1.1, cooldown=2) == Action.HOLD  # cooling: the press waits
    assert p.action(1.3, cooldown=0) == Action.FIRE
    assert p.action(1.5, cooldown=3) == Action.HOLD  # the cooling state confirms the shot
    p.on_fire(True, now=2.0)
    assert p.action(2.4, cooldown=1) == Action.HOLD
    assert p.action(2.6, cooldown=0) == Action.HOLD  # the press lapsed (0.6 s > 0.5 s)
    assert p.counts == {"twists": 2, "fires": 3, "refused": 0, "fired": 2, "lapsed": 1}
    with pytest.raises(ValueError, match="timeout_s"):
        HumanPilot(timeout_s=0.0)


def test_a_fire_answer_that_did_not_take_effect_is_answered_again() -> None:
    """The press is spent only when a state shows the weapon cooling after a FIRE answer: a FIRE the arena
    refused as late or defaulted is answered again at the next ready step; a press while one is pending
    does not make a second shot."""
    p = HumanPilot(timeout_s=0.5)
    p.on_fire(True, now=0.0)
    assert p.action(0.1, cooldown=0) == Action.FIRE
    assert p.action(0.1, cooldown=0) == Action.FIRE  # asked again for the same step (a newer command)
    assert p.fire_pending
    assert p.action(0.2, cooldown=0) == Action.FIRE  # not cooling: the shot did not happen, fire again
    p.on_fire(True, now=0.25)  # pressed again before the shot showed: the same press
    assert p.action(0.3, cooldown=4) == Action.HOLD and not p.fire_pending
    assert p.action(0.6, cooldown=0) == Action.HOLD  # one shot for the presses
    assert p.counts["fired"] == 1 and p.counts["fires"] == 2 and p.counts["lapsed"] == 0
    p.on_fire(True, now=1.0)
    assert p.action(1.1, cooldown=0) == Action.FIRE
    assert p.action(1.6, cooldown=0) == Action.HOLD  # never taken, and now stale: lapsed
    assert p.counts["lapsed"] == 1 and p.counts["fired"] == 1


def test_keyboard_on_a_fake_terminal() -> None:
    """Arrow keys, space and the teleop letters through a pseudo-terminal in cbreak mode; q quits."""
    master, slave = pty.openpty()
    got: list[KeyCommand] = []
    stop, ready = threading.Event(), threading.Event()
    reader = threading.Thread(target=read_keys, args=(slave, got.append, stop, ready))
    reader.start()
    try:
        assert ready.wait(30), "the reader did not start"
        # an escape sequence split over two writes, application-mode arrows, a key of nobody's, then quit
        for chunk in (b"\x1b[D", b"\x1b", b"[C", b" \x1bOA\x1b[Bxk", b"j", b"q"):
            os.write(master, chunk)
        reader.join(timeout=30)
        assert not reader.is_alive(), "q did not end the reader"
    finally:
        stop.set()
        reader.join(timeout=5)
        os.close(master)
        os.close(slave)
    assert [c.key for c in got] == ["left", "right", "fire", "up", "down", "stop", "left"]
    assert got[0].twist == (0.0, 1.0) and got[1].twist == (0.0, -1.0) and got[2].fire
    assert got[3].twist == (1.0, 0.0) and got[4].twist == (-1.0, 0.0) and got[5].twist == (0.0, 0.0)
    # what the pilot makes of them
    assert [twist_action(*c.twist) for c in got if c.twist] == [
        Action.TURN_LEFT, Action.TURN_RIGHT, Action.ACCELERATE, Action.DECELERATE, Action.HOLD, Action.TURN_LEFT,
    ]  # fmt: skip


def test_key_decoder_keeps_a_partial_sequence() -> None:
    d = KeyDecoder()
    assert list(d.feed(b"\x1b")) == [] and list(d.feed(b"[")) == [] and list(d.feed(b"D")) == ["left"]


def test_client_commands_accept_only_the_human_uavs_topics() -> None:
    topics = command_topics(["/arena1"], ["adv1"])
    assert topics == {
        "/arena1/uav/adv1/cmd_vel": ros_topics.TWIST_TYPE,
        "/arena1/uav/adv1/fire": ros_topics.BOOL_TYPE,
    }
    cc = ClientCommands(topics)
    cc.advertise(1, 10, "/arena1/uav/adv1/cmd_vel", "json", "geometry_msgs/msg/Twist")
    cc.advertise(1, 11, "/arena1/uav/adv1/fire", "cdr", "std_msgs/Bool")
    for args, reason in (
        (("/arena1/uav/adv2/cmd_vel", "json", "geometry_msgs/msg/Twist"), "topic"),
        (("/arena1/actions", "json", "uav_duel_msgs/msg/UavAction"), "topic"),
        (("/arena1/uav/adv1/cmd_vel", "json", "std_msgs/msg/Bool"), "schema"),
        (("/arena1/uav/adv1/fire", "protobuf", "std_msgs/msg/Bool"), "encoding"),
    ):
        with pytest.raises(CommandRefused) as e:
            cc.advertise(1, 12, *args)
        assert e.value.reason == reason
    twist = json.dumps({"linear": {"x": 0.5}, "angular": {"z": -1}}).encode()
    assert cc.message(1, 10, twist) == ("/arena1/uav/adv1/cmd_vel", Twist((0.5, 0.0, 0.0), (0.0, 0.0, -1.0)))
    assert cc.message(1, 11, b"\x00\x01\x00\x00\x01") == ("/arena1/uav/adv1/fire", Bool(True))
    for client, channel, data, reason in (
        (1, 12, twist, "channel"),  # the refused channel
        (2, 10, twist, "channel"),  # another client's channel id
        (1, 10, b'{"angular": {"z": "left"}}', "payload"),
        (1, 10, b'{"linear": {"x": 1e999}}', "payload"),  # inf
        (1, 11, b"\x00\x01\x00\x00\x07", "payload"),
    ):
        with pytest.raises(CommandRefused) as e:
            cc.message(client, channel, data)
        assert e.value.reason == reason
    cc.unadvertise(1, 10)
    with pytest.raises(CommandRefused):
        cc.message(1, 10, twist)
    assert cc.counts["forwarded"] == 2 and cc.counts["advertised"] == 2 and cc.refused() == 10


def test_cdr_twist_decodes_as_rclpy_serializes_it() -> None:
    from geometry_msgs.msg import Twist as RosTwist
    from rclpy.serialization import serialize_message

    m = RosTwist()
    m.linear.x, m.linear.z, m.angular.z = 1.0, 0.25, -0.5
    assert decode(ros_topics.TWIST_TYPE, "cdr", serialize_message(m)) == Twist(
        (1.0, 0.0, 0.25), (0.0, 0.0, -0.5)
    )
    be = b"\x00\x00\x00\x00" + struct.pack(">6d", 0, 0, 0, 0, 0, 1.0)
    assert decode(ros_topics.TWIST_TYPE, "cdr", be) == Twist((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))


def test_play_file_makes_a_human_swarm_with_a_viewer(tmp_path: Path) -> None:
    from uav_duel_agents.fly import prepare_run
    from uav_duel_agents.play import default_play_file, play_overrides

    src = default_play_file()
    data = play_overrides(yaml.safe_load(src.read_text()), speed=0.25, port=0)
    _, config = prepare_run(src, data, tmp_path / "run", blue="random", episodes=2)
    procs = {p.name: p for p in config.processes}
    arena, human, viewer = procs["arena1/arena"], procs["arena1/adv1"], procs["viewer"]
    assert arena.params["mode"] == "realtime" and arena.params["realtime_speed"] == 0.25
    assert arena.params["episodes"] == 2 and procs["arena1/agt1"].params["policy"] == "random"
    assert human.params["policy"] == "human" and human.params["reanswer"] is True
    assert procs["arena1/adv2"].params["policy"] == "actor"
    assert viewer.params["command_uavs"] == ["adv1"] and viewer.params["arena_namespaces"] == ["/arena1"]
    assert viewer.params["log_scores"] is True and viewer.params["port"] == 0
    assert "arena1/recorder" in procs
    alone = play_overrides(yaml.safe_load(src.read_text()), alone=True)
    _, config = prepare_run(src, alone, tmp_path / "alone")
    assert [p.name for p in config.processes if p.role == "agent"][:2] == ["arena1/adv1", "arena1/agt1"]
    # --blue team: blue flies the teammates' policy file in the mirror
    mirrored = play_overrides(yaml.safe_load(src.read_text()), blue_team=True)
    _, config = prepare_run(src, mirrored, tmp_path / "mirrored")
    procs = {p.name: p for p in config.processes}
    for uav in ("agt1", "agt2", "agt3"):
        bp = procs[f"arena1/{uav}"].params
        assert (bp["policy"], bp["mirror"], bp["live_weights"]) == ("actor", True, False)
        assert bp["policy_file"] == procs["arena1/adv2"].params["policy_file"]
    assert "mirror" not in procs["arena1/adv2"].params
    with pytest.raises(SwarmFileError, match="as many red UAVs"):
        play_overrides(yaml.safe_load(src.read_text()), alone=True, blue_team=True)


def test_shipped_play_layout_is_the_generated_one() -> None:
    from uav_duel_sim.viewer.layout import SHIPPED_PLAY, layout_json, play_layout

    text = SHIPPED_PLAY.read_text()
    assert text == layout_json(play_layout()), (
        "regenerate: python -m uav_duel_sim.viewer.layout --play adv1 "
        "--out ros2_ws/src/uav_duel_sim/config/foxglove_play_layout.json"
    )
    for needle in (
        '"/arena1/uav/adv1/cmd_vel"',
        '"/arena1/uav/adv1/fire"',
        '"/arena1/arena/score"',
        '"Teleop"',
    ):
        assert needle in text


def test_score_record_and_line() -> None:
    from types import SimpleNamespace

    from uav_duel_sim.viewer.score import Tally, score_line

    res = SimpleNamespace(
        episode=4, steps=100, names=uav_names_3v3(), hits=[2, 0, 1, 3, 0, 0], times_hit=[1, 1, 1, 0, 1, 1],
        defaulted_actions=[0, 0, 0, 0, 2, 0], winner=1, red_return=-1.5, blue_return=2.25,
    )  # fmt: skip
    tally = Tally()
    rec = tally.record(res, n_red=3)
    assert rec["red_hits"] == 3 and rec["blue_hits"] == 3 and rec["winner"] == "blue"
    assert rec["games"] == {"red": 0, "blue": 1, "draw": 0} and rec["defaulted"]["agt2"] == 2
    line = score_line(rec, "arena1")
    assert line.startswith("arena1: episode 4: hits red 3 - 3 blue (adv1 2, ")
    assert (
        "blue wins" in line
        and "games red 0 - 1 blue, 0 drawn" in line
        and "2 steps defaulted (agt2 2)" in line
    )


def uav_names_3v3() -> list[str]:
    from uav_duel_sim.core.params import uav_names

    return uav_names(3, 3)
