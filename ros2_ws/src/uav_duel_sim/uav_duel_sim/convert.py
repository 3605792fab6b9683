"""Message <-> numpy conversion: one conversion each way per message type of uav_duel_msgs.

Conversions validate what they read: a malformed message raises ``MessageError`` with the reason, and the
caller counts and logs it (nothing is applied from a message that failed validation).
"""

from __future__ import annotations

import array
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time

from uav_duel_msgs.msg import (
    ActionBatch,
    ArenaState,
    ArenaStateBatch,
    EpisodeResult,
    EpisodeResultBatch,
    RolloutBatch,
    TransitionBatch,
    UavState,
)
from uav_duel_sim.core.observation import (
    STATE_SPEED,
    STATE_X,
    STATE_Y,
    STATE_YAW,
    gather_observations,
    observation_index,
)

EPISODE_IDS = 2**32  # episode ids are uint32 in the messages: they wrap around there
# An arena node's n_envs at most (0.5 MB of ArenaStateBatch per step for 3v3): a state batch of more arenas is
# refused on its n_envs, before its arrays are read or hashed.
MAX_ENVS = 16384


class MessageError(ValueError):
    """A message that failed validation; the text says which field and why."""


# --- time ---------------------------------------------------------------------------------------------
def sim_time(step: int, dt: float, episode_offset_s: float = 0.0) -> Time:
    """Sim time of a step as builtin_interfaces/Time."""
    ns = round((episode_offset_s + step * dt) * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


# --- arena state --------------------------------------------------------------------------------------
@dataclass
class StateArrays:
    """One arena's UAV states as arrays in arena order (see docs/arena-spec.md)."""

    episode: int
    step: int
    names: list[str]
    pos: np.ndarray  # (A, 2)
    yaw: np.ndarray  # (A,)
    speed: np.ndarray  # (A,)
    cooldown: np.ndarray  # (A,)


def make_state_msgs(
    names: list[str],
    n_red: int,
    t_max: int,
    episode: int,
    step: int,
    stamp: Time,
    pos: np.ndarray,
    yaw: np.ndarray,
    speed: np.ndarray,
    cooldown: np.ndarray,
    returns: np.ndarray,
    hits: np.ndarray,
    times_hit: np.ndarray,
) -> ArenaState:
    """Build the packed ArenaState; its ``uavs`` are the per-UAV UavState messages too."""
    packed = ArenaState()
    packed.header.stamp = stamp
    packed.header.frame_id = "arena"
    packed.episode = episode
    packed.step = step
    packed.t_max = t_max
    pos_l, yaw_l, speed_l = pos.tolist(), yaw.tolist(), speed.tolist()
    cool_l, ret_l, hits_l, hit_l = cooldown.tolist(), returns.tolist(), hits.tolist(), times_hit.tolist()
    uavs = []
    for i, name in enumerate(names):
        s = UavState()
        s.header = packed.header
        s.episode = episode
        s.step = step
        s.name = name
        s.team = UavState.TEAM_RED if i < n_red else UavState.TEAM_BLUE
        s.index = i
        s.pose.x, s.pose.y = pos_l[i]
        s.pose.theta = yaw_l[i]
        s.speed = speed_l[i]
        s.cooldown = int(cool_l[i])
        s.episode_return = ret_l[i]
        s.hits = int(hits_l[i])
        s.times_hit = int(hit_l[i])
        uavs.append(s)
    packed.uavs = uavs
    return packed


def fill_state_msgs(
    packed: ArenaState,
    episode: int,
    step: int,
    stamp: Time,
    pos: np.ndarray,
    yaw: np.ndarray,
    speed: np.ndarray,
    cooldown: np.ndarray,
    returns: np.ndarray,
    hits: np.ndarray,
    times_hit: np.ndarray,
) -> ArenaState:
    """Refill, in place, an ArenaState built by `make_state_msgs` for the same UAVs (names, teams kept).

    The arena's per-step path: setting fields on existing messages costs a fraction of building new
    ones. Publishing serializes at once, so one message object can be refilled and published every step.
    """
    packed.header.stamp = stamp
    packed.episode = episode
    packed.step = step
    rows = zip(
        packed.uavs,
        pos.tolist(),
        yaw.tolist(),
        speed.tolist(),
        cooldown.tolist(),
        returns.tolist(),
        hits.tolist(),
        times_hit.tolist(),
        strict=True,
    )
    for s, (x, y), theta, v, cool, ret, n_hits, n_hit in rows:
        s.header.stamp = stamp
        s.episode = episode
        s.step = step
        pose = s.pose
        pose.x = x
        pose.y = y
        pose.theta = theta
        s.speed = v
        s.cooldown = int(cool)
        s.episode_return = ret
        s.hits = int(n_hits)
        s.times_hit = int(n_hit)
    return packed


def state_from_msg(msg: ArenaState, expected_names: list[str] | None = None) -> StateArrays:
    """Arrays from a packed ArenaState, validated (count, order, finite values)."""
    uavs = msg.uavs
    names = [u.name for u in uavs]
    if expected_names is not None and names != expected_names:
        raise MessageError(f"ArenaState.uavs names {names} != expected {expected_names}")
    if any(u.index != i for i, u in enumerate(uavs)):
        raise MessageError("ArenaState.uavs are not in arena order (index field)")
    pos = np.array([(u.pose.x, u.pose.y) for u in uavs], dtype=np.float64).reshape(len(uavs), 2)
    yaw = np.array([u.pose.theta for u in uavs], dtype=np.float64)
    speed = np.array([u.speed for u in uavs], dtype=np.float64)
    if not (np.isfinite(pos).all() and np.isfinite(yaw).all() and np.isfinite(speed).all()):
        raise MessageError("ArenaState holds a non-finite pose or speed")
    cooldown = np.array([u.cooldown for u in uavs], dtype=np.int64)
    return StateArrays(msg.episode, msg.step, names, pos, yaw, speed, cooldown)


def pack_state_into(msg: ArenaState, out: np.ndarray, expected_names: Sequence[str]) -> None:
    """Fill a preallocated (A, >=4) float64 array with each UAV's x, y, yaw, speed, validated.

    The columns are the core's packed-state layout (core.observation.STATE_X/Y/YAW/SPEED), so the result
    feeds ``gather_observations`` directly. This is the per-step path of the agent nodes: the same checks
    as ``state_from_msg`` (names in arena order, finite values) without allocating arrays per message.
    """
    uavs = msg.uavs
    if len(uavs) != len(expected_names):
        raise MessageError(f"ArenaState has {len(uavs)} UAVs, expected {len(expected_names)}")
    for k, u in enumerate(uavs):
        if u.name != expected_names[k] or u.index != k:
            raise MessageError(
                f"ArenaState.uavs[{k}] is {u.name!r} (index {u.index}), expected {expected_names[k]!r}"
            )
        pose = u.pose
        row = out[k]
        row[STATE_X] = pose.x
        row[STATE_Y] = pose.y
        row[STATE_YAW] = pose.theta
        row[STATE_SPEED] = u.speed
    if not np.isfinite(out[: len(uavs)]).all():
        raise MessageError("ArenaState holds a non-finite pose or speed")


# --- transitions --------------------------------------------------------------------------------------
@dataclass
class TransitionArrays:
    """A TransitionBatch as arrays: S steps of the joint (all-UAV) view."""

    arena: str
    seq: int
    episode: int
    first_step: int
    obs: np.ndarray  # (S, A, O) float32
    actions: np.ndarray  # (S, A) int64
    rewards: np.ndarray  # (S, A) float32
    next_obs: np.ndarray  # (S, A, O) float32
    terminated: np.ndarray  # (S,) bool
    truncated: np.ndarray  # (S,) bool
    policy_versions: np.ndarray  # (S, A) uint32
    defaulted: np.ndarray  # (S, A) bool

    @property
    def n_steps(self) -> int:
        return int(self.actions.shape[0])


def transitions_to_msg(t: TransitionArrays, stamp: Time | None = None) -> TransitionBatch:
    msg = TransitionBatch()
    if stamp is not None:
        msg.header.stamp = stamp
    s, a, o = t.obs.shape
    msg.arena = t.arena
    msg.seq = t.seq
    msg.episode = t.episode
    msg.first_step = t.first_step
    msg.n_steps, msg.n_agents, msg.obs_dim = s, a, o
    # array.array from the raw bytes: assigning a numpy array makes the message iterate it value by value
    # (~5 ms for a 100-step batch, a stall of the lockstep loop at every episode end).
    msg.obs = _typed_array("f", t.obs, np.float32)
    msg.actions = _typed_array("B", t.actions, np.uint8)
    msg.rewards = _typed_array("f", t.rewards, np.float32)
    msg.next_obs = _typed_array("f", t.next_obs, np.float32)
    msg.terminated = np.asarray(t.terminated, dtype=bool).tolist()
    msg.truncated = np.asarray(t.truncated, dtype=bool).tolist()
    msg.policy_versions = _typed_array("I", t.policy_versions, np.uint32)
    msg.defaulted = np.asarray(t.defaulted, dtype=bool).ravel().tolist()
    return msg


def _typed_array(code: str, values: np.ndarray, dtype: type) -> array.array:
    """A flat array.array of `code` holding `values` cast to `dtype` (C order), copied as bytes."""
    out = array.array(code)
    if out.itemsize != np.dtype(dtype).itemsize:  # 'I' is 4 bytes on every platform ROS supports
        raise RuntimeError(f"array typecode {code!r} is {out.itemsize} bytes, {np.dtype(dtype)} needs more")
    out.frombytes(np.ascontiguousarray(values, dtype=dtype).tobytes())
    return out


def transitions_from_msg(
    msg: TransitionBatch, n_agents: int | None = None, obs_dim: int | None = None, n_actions: int = 6
) -> TransitionArrays:
    """Arrays from a TransitionBatch; every size, range and value is checked (MessageError otherwise)."""
    s, a, o = int(msg.n_steps), int(msg.n_agents), int(msg.obs_dim)
    if s == 0 or a == 0 or o == 0:
        raise MessageError(f"TransitionBatch has an empty dimension (n_steps={s}, n_agents={a}, obs_dim={o})")
    if n_agents is not None and a != n_agents:
        raise MessageError(f"TransitionBatch.n_agents={a}, expected {n_agents}")
    if obs_dim is not None and o != obs_dim:
        raise MessageError(f"TransitionBatch.obs_dim={o}, expected {obs_dim}")
    sizes = {
        "obs": (len(msg.obs), s * a * o),
        "next_obs": (len(msg.next_obs), s * a * o),
        "actions": (len(msg.actions), s * a),
        "rewards": (len(msg.rewards), s * a),
        "policy_versions": (len(msg.policy_versions), s * a),
        "defaulted": (len(msg.defaulted), s * a),
        "terminated": (len(msg.terminated), s),
        "truncated": (len(msg.truncated), s),
    }
    for field, (got, want) in sizes.items():
        if got != want:
            raise MessageError(f"TransitionBatch.{field} has {got} values, expected {want}")
    obs = np.asarray(msg.obs, dtype=np.float32).reshape(s, a, o)
    next_obs = np.asarray(msg.next_obs, dtype=np.float32).reshape(s, a, o)
    rewards = np.asarray(msg.rewards, dtype=np.float32).reshape(s, a)
    for field, arr in (("obs", obs), ("next_obs", next_obs), ("rewards", rewards)):
        if not np.isfinite(arr).all():
            raise MessageError(f"TransitionBatch.{field} holds NaN or inf")
    actions = np.frombuffer(bytes(msg.actions), dtype=np.uint8).astype(np.int64).reshape(s, a)
    if actions.max(initial=0) >= n_actions:
        raise MessageError(f"TransitionBatch.actions has a value >= {n_actions}")
    return TransitionArrays(
        arena=msg.arena,
        seq=int(msg.seq),
        episode=int(msg.episode),
        first_step=int(msg.first_step),
        obs=obs,
        actions=actions,
        rewards=rewards,
        next_obs=next_obs,
        terminated=np.asarray(msg.terminated, dtype=bool),
        truncated=np.asarray(msg.truncated, dtype=bool),
        policy_versions=np.asarray(msg.policy_versions, dtype=np.uint32).reshape(s, a),
        defaulted=np.asarray(msg.defaulted, dtype=bool).reshape(s, a),
    )


# --- episode results ----------------------------------------------------------------------------------
def episode_result_to_msg(
    arena: str,
    episode: int,
    steps: int,
    names: list[str],
    n_red: int,
    returns: np.ndarray,
    hits: np.ndarray,
    misses: np.ndarray,
    times_hit: np.ndarray,
    defaulted: np.ndarray,
    winner: int,
    stamp: Time | None = None,
) -> EpisodeResult:
    """EpisodeResult; `winner` comes from the core (BatchArena.winner(): the one win rule)."""
    msg = EpisodeResult()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.arena = arena
    msg.episode = episode
    msg.steps = steps
    msg.names = list(names)
    msg.returns = np.asarray(returns, dtype=np.float32)
    msg.hits = [int(x) for x in hits]
    msg.misses = [int(x) for x in misses]
    msg.times_hit = [int(x) for x in times_hit]
    msg.defaulted_actions = [int(x) for x in defaulted]
    red, blue = team_returns(returns, n_red)
    msg.red_return, msg.blue_return = float(red), float(blue)
    if not winners_valid(winner):
        raise ValueError(f"winner={winner} is not one of EpisodeResult's constants")
    msg.winner = int(winner)
    return msg


def team_returns(returns: np.ndarray, n_red: int) -> tuple[np.ndarray, np.ndarray]:
    """Red's and blue's summed returns of UAV returns (..., A), in float64 (the results' team returns)."""
    r = np.asarray(returns)
    return r[..., :n_red].sum(axis=-1, dtype=np.float64), r[..., n_red:].sum(axis=-1, dtype=np.float64)


def winners_valid(winner: Any) -> bool:
    """Every value is one of EpisodeResult's WINNER_RED / WINNER_BLUE / DRAW."""
    return bool(
        np.isin(winner, (EpisodeResult.WINNER_RED, EpisodeResult.WINNER_BLUE, EpisodeResult.DRAW)).all()
    )


@dataclass
class EpisodeOutcome:
    """What a learner needs of an EpisodeResult: which arena, which episode, how long, who won."""

    arena: str
    episode: int
    steps: int
    winner: int  # EpisodeResult.WINNER_RED / WINNER_BLUE / DRAW

    @property
    def red_won(self) -> bool:
        return self.winner == EpisodeResult.WINNER_RED


def episode_outcome_from_msg(
    msg: EpisodeResult, expected_names: Sequence[str] | None = None
) -> EpisodeOutcome:
    """The outcome of an EpisodeResult, validated (names, per-UAV array sizes, winner constant)."""
    names = list(msg.names)
    if expected_names is not None and names != list(expected_names):
        raise MessageError(f"EpisodeResult.names {names} != expected {list(expected_names)}")
    for field in ("returns", "hits", "misses", "times_hit", "defaulted_actions"):
        if len(getattr(msg, field)) != len(names):
            raise MessageError(
                f"EpisodeResult.{field} has {len(getattr(msg, field))} values, expected {len(names)}"
            )
    if not winners_valid(msg.winner):
        raise MessageError(f"EpisodeResult.winner={msg.winner} is not one of its constants")
    return EpisodeOutcome(
        arena=msg.arena, episode=int(msg.episode), steps=int(msg.steps), winner=int(msg.winner)
    )


# --- batched arenas (an arena node with n_envs = N > 1): states, actions, rollouts, results -------------
# Arrays in these messages are arena-major (N rows) and built from / read into numpy in one go: assigning
# numpy arrays to a message field iterates them value by value, array.array from the raw bytes is a copy.
def env_rows(env_ids: Sequence[int], n_envs: int, what: str) -> np.ndarray:
    """The arena index of each of `n_envs` rows: `env_ids` (validated) or 0..n_envs-1 when it is empty."""
    if len(env_ids) == 0:
        return np.arange(n_envs, dtype=np.int64)
    ids = np.asarray(env_ids, dtype=np.int64)
    if ids.shape != (n_envs,):
        raise MessageError(f"{what}.env_ids has {ids.size} values, expected {n_envs} (or none)")
    if ids.size > 1 and not (np.diff(ids) > 0).all():
        raise MessageError(f"{what}.env_ids must rise strictly (arena order)")
    return ids


def round_episodes(episode: int, env_ids: np.ndarray) -> np.ndarray:
    """Episode id of each arena of a round whose arena 0 plays `episode`: (episode + k) mod 2**32."""
    return (int(episode) + np.asarray(env_ids, dtype=np.int64)) % EPISODE_IDS


def _sized(what: str, field: str, values: Sequence[Any], want: int) -> None:
    if len(values) != want:
        raise MessageError(f"{what}.{field} has {len(values)} values, expected {want}")


def _finite(what: str, field: str, arr: np.ndarray) -> None:
    if not np.isfinite(arr).all():
        raise MessageError(f"{what}.{field} holds NaN or inf")


def _check_log_probs(what: str, arr: np.ndarray) -> None:
    """Behaviour log-probabilities: finite and <= 0 (a probability is at most 1)."""
    _finite(what, "log_probs", arr)
    if arr.size and float(arr.max()) > 0.0:
        raise MessageError(f"{what}.log_probs has a value > 0 (log of a probability above 1)")


def make_state_batch(names: Sequence[str], n_red: int, t_max: int, n_envs: int) -> ArenaStateBatch:
    """An ArenaStateBatch for these UAVs and N arenas; `fill_state_batch` sets a step's values."""
    msg = ArenaStateBatch()
    msg.header.frame_id = "arena"
    msg.t_max, msg.n_envs, msg.n_red = t_max, n_envs, n_red
    msg.names = list(names)
    return msg


def fill_state_batch(
    msg: ArenaStateBatch,
    episode: int,
    step: int,
    stamp: Time,
    state: np.ndarray,
    cooldown: np.ndarray,
    opponent_phase: int = 0,
) -> ArenaStateBatch:
    """One step into a message of `make_state_batch`: `state` (N, A, 4) float64, `cooldown` (N, A), the
    phase of the arena's opponent schedule."""
    msg.header.stamp = stamp
    msg.episode, msg.step, msg.opponent_phase = episode, step, opponent_phase
    msg.state = _typed_array("d", state, np.float64)
    msg.cooldown = _typed_array("B", cooldown, np.uint8)
    return msg


@dataclass
class StateBatchArrays:
    """An ArenaStateBatch as arrays (validated)."""

    episode: int
    step: int
    t_max: int
    names: list[str]
    n_red: int
    env_ids: np.ndarray  # (N,) int64
    state: np.ndarray  # (N, A, 4) float64: x, y, yaw, speed (core.observation.STATE_*)
    cooldown: np.ndarray  # (N, A) int64
    opponent_phase: int = 0
    auth: bytes = b""  # the per-UAV tags as sent (uav_duel_sim.auth checks them)

    def episodes(self) -> np.ndarray:
        """(N,) int64: the episode id of each arena row."""
        return round_episodes(self.episode, self.env_ids)


def state_batch_from_msg(
    msg: ArenaStateBatch, expected_names: Sequence[str] | None = None
) -> StateBatchArrays:
    """Arrays from an ArenaStateBatch: names, team split, sizes and finite values checked (MessageError)."""
    w = "ArenaStateBatch"
    names, n, a = list(msg.names), int(msg.n_envs), len(msg.names)
    if n > MAX_ENVS:
        raise MessageError(f"{w}.n_envs is {n}, more than {MAX_ENVS}")
    if expected_names is not None and names != list(expected_names):
        raise MessageError(f"{w}.names {names} != expected {list(expected_names)}")
    if a < 2 or not 1 <= msg.n_red < a:
        raise MessageError(f"{w}: n_red={msg.n_red} does not split {a} UAVs into two teams")
    _sized(w, "state", msg.state, n * a * 4)
    _sized(w, "cooldown", msg.cooldown, n * a)
    state = np.frombuffer(msg.state, dtype=np.float64).reshape(n, a, 4)
    _finite(w, "state", state)
    return StateBatchArrays(
        episode=int(msg.episode),
        step=int(msg.step),
        t_max=int(msg.t_max),
        names=names,
        n_red=int(msg.n_red),
        env_ids=env_rows(msg.env_ids, n, w),
        state=state.copy(),
        cooldown=np.frombuffer(msg.cooldown, dtype=np.uint8).reshape(n, a).astype(np.int64),
        opponent_phase=int(msg.opponent_phase),
        auth=bytes(msg.auth),
    )


def fill_action_batch(
    msg: ActionBatch,
    episode: int,
    step: int,
    version: int,
    actions: np.ndarray,
    log_probs: np.ndarray | None = None,
) -> ActionBatch:
    """An agent's answer to a state batch: `actions` (N,) ints in [0, 6), `log_probs` (N,) or None."""
    msg.episode, msg.step, msg.policy_version = episode, step, version
    msg.actions = _typed_array("B", actions, np.uint8)
    msg.log_probs = _typed_array("f", log_probs, np.float32) if log_probs is not None else array.array("f")
    return msg


@dataclass
class RolloutArrays:
    """A RolloutBatch as arrays: S steps of N arenas, every UAV (the joint view), validated.

    What an on-policy learner needs per step t and arena n, and how to get it:
    every UAV's local observation ``observations()`` (S + 1, N, A, O); a global state ``states`` (S + 1, N,
    A, 4) with ``cooldowns``; ``actions`` and ``rewards`` (S, N, A); the behaviour log-probability of each
    red action ``log_probs`` (S, N, R); ``policy_versions`` and ``defaulted`` per agent and step (S, A);
    ``terminated`` / ``truncated`` (S,); the step index ``steps()`` (S,); the state after the last step
    ``states[-1]`` (bootstrapping); each arena's episode id ``episodes()`` (N,).
    """

    arena: str
    seq: int
    episode: int  # of arena 0; arena k: (episode + k) mod 2**32
    first_step: int
    n_red: int
    env_ids: np.ndarray  # (N,) int64 arena index of each row
    states: np.ndarray  # (S + 1, N, A, 4) float32 x, y, yaw, speed
    cooldowns: np.ndarray  # (S + 1, N, A) int64
    actions: np.ndarray  # (S, N, A) int64
    rewards: np.ndarray  # (S, N, A) float32
    log_probs: np.ndarray  # (S, N, R) float32
    policy_versions: np.ndarray  # (S, A) uint32
    defaulted: np.ndarray  # (S, A) bool
    terminated: np.ndarray  # (S,) bool
    truncated: np.ndarray  # (S,) bool

    @property
    def n_steps(self) -> int:
        return int(self.actions.shape[0])

    @property
    def n_envs(self) -> int:
        return int(self.actions.shape[1])

    @property
    def n_agents(self) -> int:
        return int(self.actions.shape[2])

    def steps(self) -> np.ndarray:
        """(S,) int64: the step index t of each step (first_step + s)."""
        return self.first_step + np.arange(self.n_steps, dtype=np.int64)

    def episodes(self) -> np.ndarray:
        """(N,) int64: the episode id of each arena row."""
        return round_episodes(self.episode, self.env_ids)

    def observations(self) -> np.ndarray:
        """(S + 1, N, A, O) float32: every UAV's local observation at every state of the rollout.

        The core's gather (``core.observation.gather_observations`` with ``observation_index``) of the
        float32 states, so bit for bit the arena's own observations: the states hold the core's wrapped
        yaw, and float32 rounding commutes with a gather. (``local_observations`` would wrap the float32 yaw
        once more, which moves a yaw within 1e-7 below pi to -pi.)
        """
        a = self.n_agents
        return gather_observations(self.states, observation_index(self.n_red, a - self.n_red, 4))

    def as_transitions(self) -> TransitionArrays:
        """The rollout as S * N joint transitions (step-major: row s * N + n), for a replay buffer."""
        s, n, a = self.actions.shape
        obs = self.observations()
        o = obs.shape[-1]

        def per_step(x: np.ndarray) -> np.ndarray:  # (S, A) shared by the N arenas -> (S * N, A)
            return np.broadcast_to(x[:, None], (s, n, *x.shape[1:])).reshape(s * n, *x.shape[1:])

        return TransitionArrays(
            arena=self.arena,
            seq=self.seq,
            episode=self.episode,
            first_step=self.first_step,
            obs=obs[:-1].reshape(s * n, a, o),
            actions=self.actions.reshape(s * n, a),
            rewards=self.rewards.reshape(s * n, a),
            next_obs=obs[1:].reshape(s * n, a, o),
            terminated=np.repeat(self.terminated, n),
            truncated=np.repeat(self.truncated, n),
            policy_versions=per_step(self.policy_versions),
            defaulted=per_step(self.defaulted),
        )


def rollout_to_msg(r: RolloutArrays, stamp: Time | None = None) -> RolloutBatch:
    msg = RolloutBatch()
    if stamp is not None:
        msg.header.stamp = stamp
    s, n, a = r.actions.shape
    msg.arena, msg.seq, msg.episode, msg.first_step = r.arena, r.seq, r.episode, r.first_step
    msg.n_steps, msg.n_envs, msg.n_agents, msg.n_red = s, n, a, r.n_red
    if not np.array_equal(r.env_ids, np.arange(n)):
        msg.env_ids = _typed_array("I", r.env_ids, np.uint32)
    msg.states = _typed_array("f", r.states, np.float32)
    msg.cooldowns = _typed_array("B", r.cooldowns, np.uint8)
    msg.actions = _typed_array("B", r.actions, np.uint8)
    msg.rewards = _typed_array("f", r.rewards, np.float32)
    msg.log_probs = _typed_array("f", r.log_probs, np.float32)
    msg.policy_versions = _typed_array("I", r.policy_versions, np.uint32)
    msg.defaulted = np.asarray(r.defaulted, dtype=bool).ravel().tolist()
    msg.terminated = np.asarray(r.terminated, dtype=bool).tolist()
    msg.truncated = np.asarray(r.truncated, dtype=bool).tolist()
    return msg


def rollout_from_msg(
    msg: RolloutBatch, n_agents: int | None = None, n_red: int | None = None, n_actions: int = 6
) -> RolloutArrays:
    """Arrays from a RolloutBatch; every size, range and value is checked (MessageError otherwise)."""
    w = "RolloutBatch"
    s, n, a, r = int(msg.n_steps), int(msg.n_envs), int(msg.n_agents), int(msg.n_red)
    if s == 0 or n == 0 or a == 0:
        raise MessageError(f"{w} has an empty dimension (n_steps={s}, n_envs={n}, n_agents={a})")
    if not 1 <= r < a:
        raise MessageError(f"{w}: n_red={r} does not split {a} UAVs into two teams")
    if n_agents is not None and a != n_agents:
        raise MessageError(f"{w}.n_agents={a}, expected {n_agents}")
    if n_red is not None and r != n_red:
        raise MessageError(f"{w}.n_red={r}, expected {n_red}")
    sizes = {
        "states": (s + 1) * n * a * 4,
        "cooldowns": (s + 1) * n * a,
        "actions": s * n * a,
        "rewards": s * n * a,
        "log_probs": s * n * r,
        "policy_versions": s * a,
        "defaulted": s * a,
        "terminated": s,
        "truncated": s,
    }
    for field, want in sizes.items():
        _sized(w, field, getattr(msg, field), want)
    states = np.frombuffer(msg.states, dtype=np.float32).reshape(s + 1, n, a, 4)
    rewards = np.frombuffer(msg.rewards, dtype=np.float32).reshape(s, n, a)
    log_probs = np.frombuffer(msg.log_probs, dtype=np.float32).reshape(s, n, r)
    _finite(w, "states", states)
    _finite(w, "rewards", rewards)
    _check_log_probs(w, log_probs)
    actions = np.frombuffer(bytes(msg.actions), dtype=np.uint8)
    if actions.max(initial=0) >= n_actions:
        raise MessageError(f"{w}.actions has a value >= {n_actions}")
    return RolloutArrays(
        arena=msg.arena,
        seq=int(msg.seq),
        episode=int(msg.episode),
        first_step=int(msg.first_step),
        n_red=r,
        env_ids=env_rows(msg.env_ids, n, w),
        states=states.copy(),
        cooldowns=np.frombuffer(bytes(msg.cooldowns), dtype=np.uint8).reshape(s + 1, n, a).astype(np.int64),
        actions=actions.astype(np.int64).reshape(s, n, a),
        rewards=rewards.copy(),
        log_probs=log_probs.copy(),
        policy_versions=np.asarray(msg.policy_versions, dtype=np.uint32).reshape(s, a),
        defaulted=np.asarray(msg.defaulted, dtype=bool).reshape(s, a),
        terminated=np.asarray(msg.terminated, dtype=bool),
        truncated=np.asarray(msg.truncated, dtype=bool),
    )


@dataclass
class EpisodeResultArrays:
    """An EpisodeResultBatch as arrays (validated): the N episodes of one round."""

    arena: str
    episode: int  # of arena 0
    steps: int
    env_ids: np.ndarray  # (N,) int64
    names: list[str]
    returns: np.ndarray  # (N, A) float32
    hits: np.ndarray  # (N, A) int64
    misses: np.ndarray
    times_hit: np.ndarray
    defaulted_actions: np.ndarray
    red_return: np.ndarray  # (N,) float32
    blue_return: np.ndarray
    winner: np.ndarray  # (N,) int64: EpisodeResult.WINNER_RED / WINNER_BLUE / DRAW

    def episodes(self) -> np.ndarray:
        return round_episodes(self.episode, self.env_ids)

    def outcomes(self) -> list[EpisodeOutcome]:
        """One EpisodeOutcome per arena (what a learner needs of each episode)."""
        return [
            EpisodeOutcome(self.arena, int(e), self.steps, int(w))
            for e, w in zip(self.episodes().tolist(), self.winner.tolist(), strict=True)
        ]


def episode_results_to_msg(
    arena: str,
    episode: int,
    steps: int,
    names: list[str],
    n_red: int,
    returns: np.ndarray,
    hits: np.ndarray,
    misses: np.ndarray,
    times_hit: np.ndarray,
    defaulted: np.ndarray,
    winner: np.ndarray,
    stamp: Time | None = None,
) -> EpisodeResultBatch:
    """EpisodeResultBatch of a round: per-arena arrays (N, A) (`defaulted` may be (A,), shared by all N),
    `winner` (N,) from the core (BatchArena.winner(): the one win rule)."""
    returns = np.asarray(returns)
    n, a = returns.shape
    msg = EpisodeResultBatch()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.arena, msg.episode, msg.steps, msg.n_envs = arena, episode, steps, n
    msg.names = list(names)
    msg.returns = _typed_array("f", returns, np.float32)
    msg.hits = _typed_array("H", hits, np.uint16)
    msg.misses = _typed_array("H", misses, np.uint16)
    msg.times_hit = _typed_array("H", times_hit, np.uint16)
    msg.defaulted_actions = _typed_array("H", np.broadcast_to(defaulted, (n, a)), np.uint16)
    red, blue = team_returns(returns, n_red)
    msg.red_return, msg.blue_return = _typed_array("f", red, np.float32), _typed_array("f", blue, np.float32)
    if not winners_valid(winner):
        raise ValueError("winner holds a value that is not one of EpisodeResult's constants")
    msg.winner = _typed_array("B", winner, np.uint8)
    return msg


def episode_results_from_msg(
    msg: EpisodeResultBatch, expected_names: Sequence[str] | None = None
) -> EpisodeResultArrays:
    """Arrays from an EpisodeResultBatch, validated (names, sizes, finite returns, winner constants)."""
    w = "EpisodeResultBatch"
    names, n = list(msg.names), int(msg.n_envs)
    if expected_names is not None and names != list(expected_names):
        raise MessageError(f"{w}.names {names} != expected {list(expected_names)}")
    a = len(names)
    for field in ("returns", "hits", "misses", "times_hit", "defaulted_actions"):
        _sized(w, field, getattr(msg, field), n * a)
    for field in ("red_return", "blue_return", "winner"):
        _sized(w, field, getattr(msg, field), n)
    win = np.frombuffer(bytes(msg.winner), dtype=np.uint8).astype(np.int64)
    if not winners_valid(win):
        raise MessageError(f"{w}.winner holds a value that is not one of EpisodeResult's constants")
    returns = np.asarray(msg.returns, dtype=np.float32).reshape(n, a)
    red, blue = np.asarray(msg.red_return, np.float32), np.asarray(msg.blue_return, np.float32)
    for field, arr in (("returns", returns), ("red_return", red), ("blue_return", blue)):
        _finite(w, field, arr)

    def counts(field: str) -> np.ndarray:
        return np.asarray(getattr(msg, field), dtype=np.int64).reshape(n, a)

    return EpisodeResultArrays(
        arena=msg.arena,
        episode=int(msg.episode),
        steps=int(msg.steps),
        env_ids=env_rows(msg.env_ids, n, w),
        names=names,
        returns=returns,
        hits=counts("hits"),
        misses=counts("misses"),
        times_hit=counts("times_hit"),
        defaulted_actions=counts("defaulted_actions"),
        red_return=red,
        blue_return=blue,
        winner=win,
    )


# Fields with an arena axis, per batched type: field -> the axis before it (0: none; "s": n_steps; "s+1").
_ENV_AXIS_FIELDS: dict[str, dict[str, int | str]] = {
    "ArenaStateBatch": {"state": 0, "cooldown": 0},
    "ActionBatch": {"actions": 0, "log_probs": 0},
    "RolloutBatch": {"states": "s+1", "cooldowns": "s+1", "actions": "s", "rewards": "s", "log_probs": "s"},
    "EpisodeResultBatch": {
        **dict.fromkeys(("returns", "hits", "misses", "times_hit", "defaulted_actions"), 0),
        **dict.fromkeys(("red_return", "blue_return", "winner"), 0),
    },
}
BATCHED_TYPES = tuple(f"uav_duel_msgs/msg/{t}" for t in _ENV_AXIS_FIELDS)


def select_envs(msg: Any, envs: Sequence[int]) -> Any:
    """The rows of arenas `envs` of a batched message (a copy of its type; `env_ids` says which they are).

    For a recorder that keeps a subset of the arenas: the bag stays a sensible size and its messages stay
    valid messages of their types. Raises MessageError when the message's arrays do not fit its sizes.
    """
    kind = type(msg).__name__
    fields = _ENV_AXIS_FIELDS[kind]
    n = int(msg.n_envs) if hasattr(msg, "n_envs") else len(msg.actions)
    ids = env_rows(msg.env_ids, n, kind)
    keep = np.flatnonzero(np.isin(ids, np.asarray(list(envs), dtype=np.int64)))
    out = type(msg)()
    for name in msg.get_fields_and_field_types():
        setattr(out, name, getattr(msg, name))
    lead = {0: 1, "s": int(getattr(msg, "n_steps", 0)), "s+1": int(getattr(msg, "n_steps", 0)) + 1}
    for name, axis in fields.items():
        values = getattr(msg, name)
        if name == "log_probs" and kind == "ActionBatch" and len(values) == 0:
            continue
        rows = lead[axis]
        per = len(values) // max(rows * n, 1)
        if per * rows * n != len(values) or (len(values) == 0 and n):
            raise MessageError(f"{kind}.{name} has {len(values)} values, not a multiple of {rows} x {n}")
        arr = np.asarray(values).reshape(rows, n, per)[:, keep]
        if isinstance(values, array.array):
            picked = array.array(values.typecode)
            picked.frombytes(np.ascontiguousarray(arr).tobytes())
        else:  # bool[] fields are lists
            picked = arr.ravel().tolist()
        setattr(out, name, picked)
    if hasattr(out, "n_envs"):
        out.n_envs = int(keep.size)
    out.env_ids = _typed_array("I", ids[keep], np.uint32)
    return out
