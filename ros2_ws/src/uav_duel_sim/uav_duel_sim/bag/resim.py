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
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from uav_duel_msgs.msg import (
    ArenaState,
    ArenaStateBatch,
    EpisodeResult,
    EpisodeResultBatch,
    RolloutBatch,
    TransitionBatch,
    UavAction,
)
from uav_duel_sim import cdr, convert, ros_topics
from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.params import Action, ArenaParams

from .mcap_bag import BagError, bag_topics, iter_raw_messages, read_metadata

__all__ = [
    "Divergence",
    "EpisodeCheck",
    "EpisodeRecord",
    "RoundRecord",
    "check_episode",
    "check_round",
    "load_episodes",
    "load_rounds",
    "main",
    "resimulate",
]

log = logging.getLogger(__name__)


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
            (ros_topics.ARENA_STATE_TOPIC, "uav_duel_msgs/msg/ArenaState"),
            (ros_topics.TRANSITIONS_TOPIC, "uav_duel_msgs/msg/TransitionBatch"),
            (ros_topics.EPISODE_RESULT_TOPIC, "uav_duel_msgs/msg/EpisodeResult"),
            (ros_topics.ACTIONS_TOPIC, "uav_duel_msgs/msg/UavAction"),
        ):
            ns = ros_topics.topic_namespace(name, suffix)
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
        if suffix == ros_topics.ARENA_STATE_TOPIC:
            s = cdr.deserialize_or_none(m.data, ArenaState)
            if s is None:
                undecodable += 1
                continue
            rec(ns, s.episode).states[int(s.step)] = s
        elif suffix == ros_topics.TRANSITIONS_TOPIC:
            b = cdr.deserialize_or_none(m.data, TransitionBatch)
            try:
                t = convert.transitions_from_msg(b) if b is not None else None
            except convert.MessageError:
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
        elif suffix == ros_topics.EPISODE_RESULT_TOPIC:
            res = cdr.deserialize_or_none(m.data, EpisodeResult)
            if res is None:
                undecodable += 1
                continue
            rec(ns, res.episode).result = res
        else:
            a = cdr.deserialize_or_none(m.data, UavAction)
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
    sa = convert.state_from_msg(first, p.names)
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


# ---------------------------------------------------------------------- batched arena nodes (n_envs > 1)
@dataclass
class RoundRecord:
    """What a bag holds of one round of a batched arena node: N episodes played together."""

    arena: str
    episode: int  # arena 0's episode id; arena k plays (episode + k) mod 2**32
    states: dict[int, convert.StateBatchArrays] = field(default_factory=dict)  # step -> state batch
    rollouts: list[convert.RolloutArrays] = field(default_factory=list)
    actions: dict[int, dict[str, cdr.ActionBatchArrays]] = field(default_factory=dict)  # step -> name ->
    result: convert.EpisodeResultArrays | None = None


_BATCH_KINDS = (
    (ros_topics.ARENA_STATE_BATCH_TOPIC, "uav_duel_msgs/msg/ArenaStateBatch"),
    (ros_topics.ROLLOUT_TOPIC, "uav_duel_msgs/msg/RolloutBatch"),
    (ros_topics.EPISODE_RESULT_BATCH_TOPIC, "uav_duel_msgs/msg/EpisodeResultBatch"),
    (ros_topics.ACTION_BATCH_TOPIC, "uav_duel_msgs/msg/ActionBatch"),
)


def load_rounds(
    bag: str | Path,
    namespaces: Sequence[str] | None = None,
    start_time: int | None = None,
    end_time: int | None = None,
) -> dict[tuple[str, int], RoundRecord]:
    """Every (arena namespace, round) of the bag's batched messages (an arena node with n_envs > 1);
    optionally only these arenas' and the messages logged in [start_time, end_time) (ns)."""
    kind: dict[str, tuple[str, str]] = {}
    for name, info in bag_topics(bag).items():
        for suffix, type_name in _BATCH_KINDS:
            ns = ros_topics.topic_namespace(name, suffix)
            if ns is not None and info.type_name == type_name and (namespaces is None or ns in namespaces):
                kind[name] = (ns, suffix)
    rounds: dict[tuple[str, int], RoundRecord] = {}

    def rec(ns: str, ep: int) -> RoundRecord:
        return rounds.setdefault((ns, int(ep)), RoundRecord(ns, int(ep)))

    undecodable = 0
    for m in iter_raw_messages(bag, topics=list(kind), start_time=start_time, end_time=end_time):
        ns, suffix = kind[m.topic]
        try:
            if suffix == ros_topics.ARENA_STATE_BATCH_TOPIC:
                s = convert.state_batch_from_msg(_deserialize(m.data, ArenaStateBatch))
                rec(ns, s.episode).states[s.step] = s
            elif suffix == ros_topics.ROLLOUT_TOPIC:
                r = convert.rollout_from_msg(_deserialize(m.data, RolloutBatch))
                rec(ns, r.episode).rollouts.append(r)
            elif suffix == ros_topics.EPISODE_RESULT_BATCH_TOPIC:
                res = convert.episode_results_from_msg(_deserialize(m.data, EpisodeResultBatch))
                rec(ns, res.episode).result = res
            else:
                a = cdr.action_batch_from_bytes(m.data)
                rec(ns, a.episode).actions.setdefault(a.step, {})[a.name] = a
        except convert.MessageError:
            undecodable += 1
    if undecodable:
        log.warning("%s: %d batched messages are not valid for their topic's type: skipped", bag, undecodable)
    return rounds


def _deserialize(data: bytes, msg_type: type) -> Any:
    msg = cdr.deserialize_or_none(data, msg_type)
    if msg is None:
        raise convert.MessageError(f"not a valid {msg_type.__name__}")
    return msg


def _rows(ids: np.ndarray, envs: np.ndarray) -> np.ndarray | None:
    """Rows of arenas `envs` in a message whose rows are arenas `ids` (None: some are not in it)."""
    rows = np.searchsorted(ids, envs)
    if rows.size and (
        rows.max() >= ids.size or not np.array_equal(ids[np.minimum(rows, ids.size - 1)], envs)
    ):
        return None
    return rows


def round_params(first: convert.StateBatchArrays, params: ArenaParams | None) -> ArenaParams:
    """`params` checked against a round's first state batch; without them the defaults, fitted to it."""
    a = len(first.names)
    p = params or ArenaParams()
    if (p.t_max, p.n_red, p.n_blue) != (first.t_max, first.n_red, a - first.n_red):
        if params is not None:
            raise ValueError(
                f"--params say t_max={p.t_max}, {p.n_red}v{p.n_blue}; the bag says t_max={first.t_max}, "
                f"{first.n_red}v{a - first.n_red}"
            )
        p = p.replace(t_max=first.t_max, n_red=first.n_red, n_blue=a - first.n_red)
    return p


def round_actions(
    rec: RoundRecord, step: int, envs: np.ndarray, default_action: int = 0
) -> np.ndarray | None:
    """The actions (K, A) the arenas `envs` applied at `step`: the rollout's (defaults included), else
    the agents' ActionBatches (`default_action` for a missing one); None when neither was recorded."""
    for r in rec.rollouts:
        rows = _rows(r.env_ids, envs)
        if rows is not None and r.first_step <= step < r.first_step + r.n_steps:
            return r.actions[step - r.first_step][rows]
    sent_at = rec.actions.get(step)
    if sent_at is None or 0 not in rec.states:
        return None
    names = rec.states[0].names
    actions = np.full((envs.size, len(names)), default_action, np.int64)
    for i, nm in enumerate(names):
        sent = sent_at.get(nm)
        if sent is None:
            continue
        ids = sent.env_ids.astype(np.int64) if sent.env_ids.size else np.arange(sent.actions.size)
        rows = _rows(ids, envs)
        if rows is not None:
            actions[:, i] = sent.actions[rows]
    return actions


def check_round(
    rec: RoundRecord, params: ArenaParams | None = None, default_action: int = 0
) -> list[EpisodeCheck]:
    """Re-simulate the recorded arenas of one round together (one BatchArena) from their step-0 state.

    Compared per arena, as `check_episode` does for one: the state batches' float64 x, y, yaw, speed bit for
    bit and the cooldowns exactly; the rollouts' float32 states and rewards bit for bit after rounding the
    core's values; the results exactly. One EpisodeCheck per arena; an arena's first divergence ends its
    comparison (the others go on).
    """
    first = rec.states.get(0)
    if first is None:
        ids = {int(e) for r in rec.rollouts for e in r.episodes()} or {rec.episode}
        reason = "no ArenaStateBatch of step 0: the float64 state to start from is missing"
        return [EpisodeCheck(rec.arena, e, "skipped", reason=reason) for e in sorted(ids)]
    a = len(first.names)
    p = round_params(first, params)
    envs, names = first.env_ids, first.names
    checks = [EpisodeCheck(rec.arena, int(e), "ok", first_step=0) for e in first.episodes()]
    live = np.ones(envs.size, bool)

    def compare(
        step: int, fld: str, subfields: Sequence[str], recorded: np.ndarray, simulated: np.ndarray
    ) -> None:
        """Mark the arenas whose `recorded` (K, A[, F]) differ from `simulated` (a live arena's first only)."""
        bad = (recorded != simulated).reshape(envs.size, a, -1)
        for k in np.flatnonzero(bad.any(axis=(1, 2)) & live):
            i, j = (int(x[0]) for x in np.nonzero(bad[k]))
            got, want = np.reshape(recorded, bad.shape)[k, i, j], np.reshape(simulated, bad.shape)[k, i, j]
            where = f"{fld}.{subfields[j]}" if len(subfields) > 1 else fld
            checks[k].status = "diverged"
            checks[k].divergence = Divergence(
                rec.arena, checks[k].episode, step, names[i], where, got.item(), want.item()
            )
            live[k] = False

    core = BatchArena(p, n_envs=envs.size)
    s0 = first.state
    core.set_state(pos=s0[..., :2], yaw=s0[..., 2], speed=s0[..., 3], cooldown=first.cooldown, t=0)
    # step -> (rollout, index, rows): its state at that step, and its step from it (s < n_steps)
    states_at: dict[int, tuple[convert.RolloutArrays, int, np.ndarray]] = {}
    steps_at: dict[int, tuple[convert.RolloutArrays, int, np.ndarray]] = {}
    for r in rec.rollouts:
        rows = _rows(r.env_ids, envs)
        if rows is not None:
            for s in range(r.n_steps + 1):
                states_at.setdefault(r.first_step + s, (r, s, rows))
                if s < r.n_steps:
                    steps_at[r.first_step + s] = (r, s, rows)
    xyzv = ("x", "y", "yaw", "speed")

    def packed() -> tuple[np.ndarray, np.ndarray]:
        st = core.state
        return np.concatenate([st.pos, st.yaw[..., None], st.speed[..., None]], axis=-1), st.cooldown

    for step in range(p.t_max + 1):
        state, cool = packed()
        recorded = rec.states.get(step)
        rows = _rows(recorded.env_ids, envs) if recorded is not None else None
        if rows is not None:
            compare(step, "state", xyzv, recorded.state[rows], state)
            compare(step, "cooldown", ("",), recorded.cooldown[rows], cool)
        if step in states_at:
            r, s, rr = states_at[step]
            compare(step, "rollout.state", xyzv, r.states[s][rr], state.astype(np.float32))
            compare(step, "rollout.cooldown", ("",), r.cooldowns[s][rr], cool)
        if step == p.t_max or not live.any():
            break
        actions = round_actions(rec, step, envs, default_action)
        if actions is None:
            for k in np.flatnonzero(live):
                checks[k].status, checks[k].reason = "incomplete", f"no actions recorded for step {step}"
            live[:] = False
            break
        res = core.step(actions)
        if step in steps_at:
            r, s, rr = steps_at[step]
            compare(step, "rollout.reward", ("",), r.rewards[s][rr], res.rewards)
        for k in np.flatnonzero(live):
            checks[k].steps_checked += 1
    if rec.result is not None and live.any():
        res_rows = _rows(rec.result.env_ids, envs)
        if res_rows is not None:
            r, st = rec.result, core.state
            step = p.t_max
            compare(step, "result.returns", ("",), r.returns[res_rows], st.returns.astype(np.float32))
            compare(step, "result.hits", ("",), r.hits[res_rows], st.hits)
            compare(step, "result.misses", ("",), r.misses[res_rows], st.misses + st.cooldown_fires)
            compare(step, "result.times_hit", ("",), r.times_hit[res_rows], st.times_hit)
            team = core.team_returns().astype(np.float32)
            for fld, got, want in (
                ("result.red_return", r.red_return[res_rows], team[:, 0]),
                ("result.blue_return", r.blue_return[res_rows], team[:, 1]),
                ("result.winner", r.winner[res_rows], core.winner().astype(np.int64)),
            ):
                wide = np.repeat(got[:, None], a, axis=1), np.repeat(want[:, None], a, axis=1)
                compare(step, fld, ("",), *wide)
    return checks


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
    out = [
        check_episode(recs[k], params or stored.get(k[0]) or stored.get("*"), default_action)
        for k in sorted(recs)
        if episodes is None or k[1] in episodes
    ]
    rounds = load_rounds(bag)  # batched arena nodes: every arena of a round at once
    for k in sorted(rounds):
        checks = check_round(rounds[k], params or stored.get(k[0]) or stored.get("*"), default_action)
        out += [c for c in checks if episodes is None or c.episode in episodes]
    return out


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
    except (BagError, ValueError, convert.MessageError) as e:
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
