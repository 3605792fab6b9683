"""Re-simulate a bag through the core and check that it reproduces the recorded states exactly.

For every recorded episode of every arena in the bag: the core (`BatchArena`, one arena) is set to the
episode's first recorded ArenaState, fed the actions the arena applied (TransitionBatch.actions, which
hold the lockstep defaults; without transitions, the UavAction messages with `--default-action` for
missing ones), and after each step compared with the recorded state of that step:

* float64 message fields (pose x, y, theta) bit for bit;
* float32 message fields (speed, episode_return; the transitions' rewards, obs, next_obs) bit for bit
  after rounding the core's value to float32, which is exactly what the arena did to publish it;
* integer fields (cooldown, hits, times_hit) and, at the end, the EpisodeResult (returns, hits, misses,
  times_hit, team returns, winner) exactly.

Exactness needs the true float64 state at the start: pose is float64 in the message, speed only float32,
so an episode is checked from step 0 (where the speed is the spawn speed, a float32-exact value in the
default parameters); an episode whose recording starts later is reported as skipped. The arena's
parameters come from ``--params FILE`` (YAML/JSON of ArenaParams fields), else from the bag's custom_data
"arena_params:<arena namespace>" (JSON; the recorder asks the arena node for them), else the defaults
with t_max and team sizes taken from the messages.

    ros2 run uav_duel_sim resim BAG [--params F] [--episodes 0,3] [--json OUT]
    python -m uav_duel_sim.bag.resim BAG

Exit status: 0 every checked episode reproduced, 1 a divergence (the first one of each episode is
printed: arena, episode, step, UAV, field, recorded and simulated values), 2 bad input or nothing to check.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from uav_duel_msgs.msg import ArenaState, EpisodeResult, TransitionBatch, UavAction
from uav_duel_sim import ros_io
from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.params import Action, ArenaParams

from .mcap_bag import BagError, bag_topics, iter_raw_messages, read_metadata

__all__ = [
    "Divergence",
    "EpisodeCheck",
    "EpisodeRecord",
    "check_episode",
    "load_episodes",
    "main",
    "resimulate",
]

log = logging.getLogger(__name__)


def _suffix_ns(topic: str, suffix: str) -> str | None:
    """The arena namespace of `topic` if it is that arena's `suffix` topic ("/a1/arena/state" -> "/a1")."""
    tail = "/" + suffix
    if topic == tail:
        return "/"
    if topic.endswith(tail):
        return topic[: -len(tail)]
    return None


@dataclass
class EpisodeRecord:
    """What a bag holds of one episode of one arena."""

    arena: str
    episode: int
    states: dict[int, ArenaState] = field(default_factory=dict)
    actions: dict[int, np.ndarray] = field(default_factory=dict)  # step -> (A,) applied actions
    rewards: dict[int, np.ndarray] = field(default_factory=dict)  # step -> (A,) float32
    obs: dict[int, np.ndarray] = field(default_factory=dict)  # step -> (A, O) float32
    next_obs: dict[int, np.ndarray] = field(default_factory=dict)
    uav_actions: dict[int, dict[str, int]] = field(default_factory=dict)  # step -> name -> action
    result: EpisodeResult | None = None


def load_episodes(bag: str | Path) -> dict[tuple[str, int], EpisodeRecord]:
    """Every (arena namespace, episode) of the bag with its states, actions, transitions and result."""
    topics = bag_topics(bag)
    kind: dict[str, tuple[str, str]] = {}
    for name, info in topics.items():
        for suffix, type_name in (
            (ros_io.ARENA_STATE_TOPIC, "uav_duel_msgs/msg/ArenaState"),
            (ros_io.TRANSITIONS_TOPIC, "uav_duel_msgs/msg/TransitionBatch"),
            (ros_io.EPISODE_RESULT_TOPIC, "uav_duel_msgs/msg/EpisodeResult"),
            (ros_io.ACTIONS_TOPIC, "uav_duel_msgs/msg/UavAction"),
        ):
            ns = _suffix_ns(name, suffix)
            if ns is not None and info.type_name == type_name:
                kind[name] = (ns, suffix)
    episodes: dict[tuple[str, int], EpisodeRecord] = {}

    def rec(ns: str, ep: int) -> EpisodeRecord:
        key = (ns, int(ep))
        if key not in episodes:
            episodes[key] = EpisodeRecord(ns, int(ep))
        return episodes[key]

    undecodable = 0
    for m in iter_raw_messages(bag, topics=list(kind)):
        ns, suffix = kind[m.topic]
        if suffix == ros_io.ARENA_STATE_TOPIC:
            s = ros_io.deserialize_or_none(m.data, ArenaState)
            if s is None:
                undecodable += 1
                continue
            rec(ns, s.episode).states[int(s.step)] = s
        elif suffix == ros_io.TRANSITIONS_TOPIC:
            b = ros_io.deserialize_or_none(m.data, TransitionBatch)
            try:
                t = ros_io.transitions_from_msg(b) if b is not None else None
            except ros_io.MessageError:
                t = None
            if t is None:
                undecodable += 1
                continue
            r = rec(ns, t.episode)
            for k in range(t.n_steps):
                step = t.first_step + k
                r.actions[step] = t.actions[k]
                r.rewards[step] = t.rewards[k]
                r.obs[step] = t.obs[k]
                r.next_obs[step] = t.next_obs[k]
        elif suffix == ros_io.EPISODE_RESULT_TOPIC:
            res = ros_io.deserialize_or_none(m.data, EpisodeResult)
            if res is None:
                undecodable += 1
                continue
            rec(ns, res.episode).result = res
        else:
            a = ros_io.deserialize_or_none(m.data, UavAction)
            if a is None:
                undecodable += 1
                continue
            rec(ns, a.episode).uav_actions.setdefault(int(a.step), {})[a.name] = int(a.action)
    if undecodable:  # what a rogue publisher may have put on the wire: recorded, never applied by the arena
        log.warning("%s: %d messages are not valid for their topic's type: skipped", bag, undecodable)
    return episodes


@dataclass
class Divergence:
    arena: str
    episode: int
    step: int
    uav: str
    field: str
    recorded: Any
    simulated: Any

    def __str__(self) -> str:
        return (
            f"arena {self.arena} episode {self.episode} step {self.step} uav {self.uav}: {self.field} "
            f"recorded {self.recorded!r} simulated {self.simulated!r}"
        )


@dataclass
class EpisodeCheck:
    arena: str
    episode: int
    status: str  # "ok" | "diverged" | "incomplete" | "skipped"
    first_step: int = -1
    steps_checked: int = 0
    reason: str = ""
    divergence: Divergence | None = None


def _f32(x: float) -> float:
    return float(np.float32(x))


def _params_for(base: ArenaParams | None, first: ArenaState) -> ArenaParams:
    n_red = sum(1 for u in first.uavs if u.team == 0)
    n_blue = len(first.uavs) - n_red
    p = base or ArenaParams()
    if (p.t_max, p.n_red, p.n_blue) != (first.t_max, n_red, n_blue):
        if base is not None:
            raise ValueError(
                f"--params say t_max={p.t_max}, {p.n_red}v{p.n_blue}; the bag says t_max={first.t_max}, "
                f"{n_red}v{n_blue}"
            )
        p = p.replace(t_max=int(first.t_max), n_red=n_red, n_blue=n_blue)
    return p


def check_episode(
    rec: EpisodeRecord, params: ArenaParams | None = None, default_action: int = 0
) -> EpisodeCheck:
    """Re-simulate one episode from its first recorded state (see the module doc for what is compared)."""
    out = EpisodeCheck(rec.arena, rec.episode, "ok")
    if not rec.states:
        out.status, out.reason = "skipped", "no ArenaState recorded"
        return out
    step0 = min(rec.states)
    out.first_step = step0
    if step0 != 0:
        out.status = "skipped"
        out.reason = (
            f"recording starts at step {step0}: the float32 speed in UavState cannot seed an exact run"
        )
        return out
    first = rec.states[step0]
    p = _params_for(params, first)
    names = [u.name for u in first.uavs]
    sa = ros_io.state_from_msg(first, p.names)
    core = BatchArena(p, n_envs=1)
    obs = core.set_state(
        pos=sa.pos[None], yaw=sa.yaw[None], speed=sa.speed[None], cooldown=sa.cooldown[None], t=[step0]
    )

    def diverge(step: int, uav: str, fld: str, recorded: Any, simulated: Any) -> EpisodeCheck:
        out.status = "diverged"
        out.divergence = Divergence(rec.arena, rec.episode, step, uav, fld, recorded, simulated)
        return out

    def compare_f32(step: int, fld: str, recorded: np.ndarray, simulated: np.ndarray) -> EpisodeCheck | None:
        rec32 = np.asarray(recorded, np.float32)
        sim32 = np.asarray(simulated, np.float32)
        bad = np.flatnonzero((rec32 != sim32).reshape(rec32.shape[0], -1).any(axis=1))
        if bad.size:
            i = int(bad[0])
            j = int(np.flatnonzero(np.atleast_1d(rec32[i] != sim32[i]).ravel())[0])
            where = f"{fld}[{j}]" if rec32.ndim > 1 else fld
            return diverge(step, names[i], where, float(np.ravel(rec32[i])[j]), float(np.ravel(sim32[i])[j]))
        return None

    for step in range(step0, p.t_max):
        if step in rec.obs and (d := compare_f32(step, "transition.obs", rec.obs[step], obs[0])):
            return d
        if step in rec.actions:
            actions = np.asarray(rec.actions[step], np.int64)
        elif step in rec.uav_actions:
            given = rec.uav_actions[step]
            actions = np.array([given.get(n, default_action) for n in names], np.int64)
        else:
            out.status = "incomplete"
            out.reason = f"no actions recorded for step {step}"
            return out
        res = core.step(actions[None])
        obs = res.obs
        if step in rec.rewards and (
            d := compare_f32(step, "transition.reward", rec.rewards[step], res.rewards[0])
        ):
            return d
        if step in rec.next_obs and (
            d := compare_f32(step, "transition.next_obs", rec.next_obs[step], obs[0])
        ):
            return d
        recorded = rec.states.get(step + 1)
        if recorded is None:
            continue
        st = core.state
        for i, u in enumerate(recorded.uavs):
            checks = (
                ("pose.x", u.pose.x, float(st.pos[0, i, 0])),
                ("pose.y", u.pose.y, float(st.pos[0, i, 1])),
                ("pose.theta", u.pose.theta, float(st.yaw[0, i])),
                ("speed", u.speed, _f32(st.speed[0, i])),
                ("cooldown", u.cooldown, int(st.cooldown[0, i])),
                ("episode_return", u.episode_return, _f32(st.returns[0, i])),
                ("hits", u.hits, int(st.hits[0, i])),
                ("times_hit", u.times_hit, int(st.times_hit[0, i])),
            )
            for fld, r, s in checks:
                if r != s:  # bitwise for the float64 fields, float32-rounded for the float32 ones
                    return diverge(step + 1, u.name, fld, r, s)
        out.steps_checked += 1
    if rec.result is not None:
        r, st = rec.result, core.state
        for fld, recorded_arr, sim in (
            ("result.returns", r.returns, st.returns[0].astype(np.float32)),
            ("result.hits", r.hits, st.hits[0]),
            # EpisodeResult.misses counts the shots pressed while cooling too (arena_node, the msg doc)
            ("result.misses", r.misses, st.misses[0] + st.cooldown_fires[0]),
            ("result.times_hit", r.times_hit, st.times_hit[0]),
        ):
            for i, (a, b) in enumerate(zip(list(recorded_arr), sim.tolist(), strict=False)):
                if a != b:
                    return diverge(p.t_max, names[i], fld, a, b)
        team = core.team_returns()[0]
        for fld, a, b in (
            ("result.red_return", r.red_return, _f32(team[0])),
            ("result.blue_return", r.blue_return, _f32(team[1])),
            ("result.winner", r.winner, int(core.winner()[0])),
        ):
            if a != b:
                return diverge(p.t_max, "-", fld, a, b)
    return out


def load_params_file(path: str) -> ArenaParams:
    """ArenaParams from a YAML/JSON mapping of its fields (an ``arena:`` section is accepted)."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as e:
        raise ValueError(f"--params {path}: {e}") from None
    if isinstance(data, dict) and isinstance(data.get("arena"), dict):
        data = data["arena"]
    return ArenaParams.from_dict(data or {})


def bag_arena_params(bag: str | Path) -> dict[str, ArenaParams]:
    """Arena namespace -> the ArenaParams the recorder stored in custom_data ("arena_params:<ns>")."""
    try:
        custom = read_metadata(bag).get("custom_data") or {}
    except BagError:
        return {}
    out = {}
    for key, value in custom.items():
        if key == "arena_params" or key.startswith("arena_params:"):
            try:
                out[key.partition(":")[2] or "*"] = ArenaParams.from_dict(json.loads(value))
            except (ValueError, TypeError) as e:
                raise ValueError(f"custom_data {key} of {bag} is not a valid ArenaParams: {e}") from None
    return out


def resimulate(
    bag: str | Path,
    params: ArenaParams | None = None,
    episodes: set[int] | None = None,
    default_action: int = int(Action.HOLD),
) -> list[EpisodeCheck]:
    """Check every (selected) episode of the bag; one EpisodeCheck per (arena, episode), in order.

    `params` applies to every arena; without it each arena's come from the bag (else the defaults).
    """
    stored = {} if params is not None else bag_arena_params(bag)
    recs = load_episodes(bag)
    return [
        check_episode(recs[k], params or stored.get(k[0]) or stored.get("*"), default_action)
        for k in sorted(recs)
        if episodes is None or k[1] in episodes
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="resim", description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", help="bag directory or .mcap file")
    ap.add_argument("--params", help="YAML/JSON file of ArenaParams fields (an 'arena:' section is accepted)")
    ap.add_argument("--episodes", help="comma-separated episode numbers (default: all)")
    ap.add_argument("--default-action", type=int, default=int(Action.HOLD), help="for missing UavActions")
    ap.add_argument("--json", help="write the per-episode report here")
    args = ap.parse_args([a for a in (sys.argv[1:] if argv is None else argv) if a != "--ros-args"])
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    bag = Path(args.bag)
    try:
        params = load_params_file(args.params) if args.params else None
        wanted = {int(x) for x in args.episodes.split(",")} if args.episodes else None
        checks = resimulate(bag, params, wanted, args.default_action)
    except (BagError, ValueError, ros_io.MessageError) as e:
        log.error("resim: %s", e)
        return 2
    counts: dict[str, int] = {}
    for c in checks:
        counts[c.status] = counts.get(c.status, 0) + 1
        if c.status == "diverged":
            log.error("DIVERGED %s", c.divergence)
        elif c.status != "ok":
            log.warning("%s: arena %s episode %d: %s", c.status, c.arena, c.episode, c.reason)
    ok_steps = sum(c.steps_checked for c in checks)
    log.info(
        "resim %s: %s; %d states compared (float64 fields bitwise, float32 fields bitwise after rounding)",
        bag, ", ".join(f"{v} {k}" for k, v in sorted(counts.items())) or "no episodes", ok_steps,
    )  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps([asdict(c) for c in checks], indent=1, default=str))
    if counts.get("diverged"):
        return 1
    return 0 if counts.get("ok") else 2


if __name__ == "__main__":
    sys.exit(main())
