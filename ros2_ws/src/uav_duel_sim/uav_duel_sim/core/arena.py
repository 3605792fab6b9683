"""N independent arenas stepped in one vectorised call (docs/arena-spec.md §11).

A single arena is `BatchArena(params, n_envs=1)`: there is no second implementation. A step is a fixed
sequence of whole-array numpy operations, with no Python loop over arenas or UAVs (the only loop runs
over the K-1 extra opponent slots of the nearest-opponent search, K = opponent team size).

Why the internals look the way they do (none of this is API; `state` returns the documented shapes):
  * Arrays are agent-major with the arena axis last, e.g. (A, N): every ufunc then runs one long
    contiguous inner loop, which is what makes N = 4096 fast; numpy is slow on short inner loops and on
    reductions over a short last axis.
  * The per-UAV state is one packed array `_s` (5, A, N): x, y, yaw, speed, cooldown, and the effect of
    each action is one row of a lookup table, so the dynamics and their clipping are a handful of calls:
    at N = 1 the cost is the number of numpy calls, not the arithmetic.
  * cos/sin of the yaw are carried along and rotated by the turn angle instead of recomputed: float64
    cos/sin cost ~25 ns per value in numpy, a rotation a few additions. They equal cos/sin of the
    stored yaw to about 1e-15; reset() and set_state() recompute them exactly.
  * Reward terms of a step live in one (9, A, N) matrix, rewards = reward_weights @ terms.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .observation import STATE_SPEED, STATE_X, STATE_Y, STATE_YAW, observation_index, wrap_angle
from .params import DRAW, N_ACTIONS, REWARD_TERMS, WIN_BLUE, WIN_RED, Action, ArenaParams

__all__ = ["ArenaState", "BatchArena", "StepInfo", "StepResult"]

_COOL = 4  # cooldown row of the packed state (after the STATE_* rows shared with observation.py)
_ROW = 5  # rows of the packed state
# Rows of the action table / increment buffer: the _ROW state increments, then these.
_FIRE, _COS_D, _MSIN_D, _PSIN_D = 5, 6, 7, 8
_N_INC = 9
# Rows of the per-step block: the REWARD_TERMS, then two event rows.
_T_BASE, _T_CHASE, _T_ALIGN, _T_BDRY, _T_FORM, _T_HIT, _T_VICTIM, _T_MISS, _T_COOLFIRE = range(9)
_N_TERMS = len(REWARD_TERMS)
_E_SHOT = _N_TERMS  # 1 where a shot was taken (FIRE with cooldown 0)
_N_BLOCK = _N_TERMS + 1
assert _N_TERMS == 9
_UNSIGNED = {1: np.uint8, 2: np.uint16, 4: np.uint32, 8: np.uint64}


@dataclasses.dataclass
class ArenaState:
    """A copy of the arenas' state (docs/arena-spec.md §2, §11); changing it changes nothing.

    pos (N, A, 2) float64, yaw (N, A) float64 in [-pi, pi), speed (N, A) float64, cooldown (N, A) int64
    (steps until FIRE is accepted again), t (N,) int64; episode bookkeeping so far: returns (N, A)
    float64, hits / times_hit / misses / shots / cooldown_fires (N, A) int64.
    """

    pos: NDArray[np.float64]
    yaw: NDArray[np.float64]
    speed: NDArray[np.float64]
    cooldown: NDArray[np.int64]
    t: NDArray[np.int64]
    returns: NDArray[np.float64]
    hits: NDArray[np.int64]
    times_hit: NDArray[np.int64]
    misses: NDArray[np.int64]
    shots: NDArray[np.int64]
    cooldown_fires: NDArray[np.int64]


class StepInfo(Mapping[str, NDArray[Any]]):
    """The info of one step: a read-only mapping whose arrays are built on first access.

    Building all ten arrays costs more than the rest of a single-arena step's bookkeeping, and most
    callers read one or two, so they are derived lazily from the step's own (never reused) buffers.
    Keys (arrays of shape (N, A) unless said; docs/arena-spec.md §11):
        "terms"         (N, A, 9) float64 unweighted REWARD_TERMS: rewards = terms @ reward_weights
        "fired"         bool    the action was FIRE
        "shot"          bool    FIRE with cooldown 0: a shot was taken
        "hits"          bool    this UAV's shot hit its target
        "missed"        bool    a shot was taken and hit nobody
        "cooldown_fire" bool    FIRE while cooling (no shot; small penalty)
        "times_hit"     int64   hits this UAV received this step (each hit counts)
        "target"        int64   arena index of the opponent a shot is judged against (nearest, §5)
        "dmin"          float64 distance to the nearest opponent after the step
        "alignment"     float64 a_i toward it after the step
    """

    KEYS = (
        "terms",
        "fired",
        "shot",
        "hits",
        "missed",
        "cooldown_fire",
        "times_hit",
        "target",
        "dmin",
        "alignment",
    )
    __slots__ = ("_align", "_block", "_cache", "_dmin", "_target_flat")

    def __init__(
        self,
        block: NDArray[np.float64],
        target_flat: NDArray[np.intp],
        dmin: NDArray[np.float64],
        align: NDArray[np.float64],
    ) -> None:
        self._block, self._target_flat, self._dmin, self._align = block, target_flat, dmin, align
        self._cache: dict[str, NDArray[Any]] | None = None

    def __getitem__(self, key: str) -> NDArray[Any]:
        if self._cache is None:
            self._cache = {}
        elif key in self._cache:
            return self._cache[key]
        b = self._block
        if key == "terms":
            value: NDArray[Any] = b[:_N_TERMS].transpose(2, 1, 0)
        elif key == "fired":
            value = (b[_E_SHOT] + b[_T_COOLFIRE]).T > 0.0
        elif key == "shot":
            value = b[_E_SHOT].T > 0.0
        elif key == "hits":
            value = b[_T_HIT].T > 0.0
        elif key == "missed":
            value = b[_T_MISS].T > 0.0
        elif key == "cooldown_fire":
            value = b[_T_COOLFIRE].T > 0.0
        elif key == "times_hit":
            value = np.rint(b[_T_VICTIM].T).astype(np.int64)
        elif key == "target":
            value = (self._target_flat // self._dmin.shape[-1]).T.astype(np.int64)
        elif key == "dmin":
            value = self._dmin.T
        elif key == "alignment":
            value = self._align.T
        else:
            raise KeyError(key)
        # Read-only: dmin and alignment are the arena's references for the next step.
        value.flags.writeable = False
        self._cache[key] = value
        return value

    def __iter__(self) -> Iterator[str]:
        return iter(self.KEYS)

    def __len__(self) -> int:
        return len(self.KEYS)


@dataclasses.dataclass(slots=True)
class StepResult:
    """What one `BatchArena.step` returns (docs/arena-spec.md §11).

    obs (N, A, obs_dim) float32 after the step; rewards (N, A) float32 (all Table 1 terms);
    terminated (N,) bool, always False (the paper's game has no terminal state); truncated (N,) bool,
    True when t reached t_max; info: a `StepInfo` mapping.
    """

    obs: NDArray[np.float32]
    rewards: NDArray[np.float32]
    terminated: NDArray[np.bool_]
    truncated: NDArray[np.bool_]
    info: StepInfo


class BatchArena:
    """N independent arenas of `params` (docs/arena-spec.md).

    Call `reset()` (or `set_state()` with positions, yaw and speed) before the first `step()`. All
    randomness (only the spawn) comes from one `np.random.Generator`: `seed` here or in `reset` makes
    episodes reproducible.
    """

    def __init__(self, params: ArenaParams | None = None, n_envs: int = 1, seed: int | None = None) -> None:
        self.params = p = params if params is not None else ArenaParams()
        if not isinstance(p, ArenaParams):
            raise ValueError(f"params must be an ArenaParams, got {type(p).__name__}")
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ValueError(f"n_envs must be an int >= 1, got {n_envs!r}")
        self.n_envs = n = int(n_envs)
        self.n_agents = a = p.n_agents
        self.n_red = p.n_red
        self.obs_dim = p.obs_dim
        self._rng = np.random.default_rng(seed)

        # The action table: column = action, rows = increment of each packed-state row (x, y are
        # overwritten with the velocity every step), FIRE flag, and the rotation by the turn angle.
        # The cooldown row is -1 for every action and the state is clipped at 0, so counting down is
        # part of the clip.
        turn, acc = p.turn_step, p.a_max
        table = np.zeros((_N_INC, N_ACTIONS))
        dpsi = np.zeros(N_ACTIONS)
        dpsi[Action.TURN_LEFT], dpsi[Action.TURN_RIGHT] = turn, -turn
        table[STATE_YAW] = dpsi
        table[STATE_SPEED, Action.ACCELERATE] = acc
        table[STATE_SPEED, Action.DECELERATE] = -acc
        table[_COOL] = -1.0
        table[_FIRE, Action.FIRE] = 1.0
        table[_COS_D] = np.cos(dpsi)
        table[_MSIN_D] = -np.sin(dpsi)
        table[_PSIN_D] = np.sin(dpsi)
        self._table = table
        hs = p.half_size
        self._lo = np.array([-hs, -hs, -np.inf, p.v_min, 0.0])[:, None, None]
        self._hi = np.array([hs, hs, np.inf, p.v_max, np.inf])[:, None, None]

        # Neighbour slots: for UAV i, NB[i] lists its K opponents then its T teammates in arena order
        # (K = larger team size, T = K - 1). With unequal teams the missing slots point at a sentinel
        # "UAV" A placed 1e150 away, which is never the nearest and never too close.
        team = np.asarray(p.teams)
        k_opp = max(p.n_red, p.n_blue)
        k_mate = k_opp - 1
        nb = np.full((a, k_opp + k_mate), a, dtype=np.intp)
        for i in range(a):
            opps = np.flatnonzero(team != team[i])
            mates = np.flatnonzero((team == team[i]) & (np.arange(a) != i))
            nb[i, : len(opps)] = opps
            nb[i, k_opp : k_opp + len(mates)] = mates
        self._k_opp, self._k_mate = k_opp, k_mate
        self._nb = nb.ravel()
        self._weights = np.asarray(p.reward_weights, dtype=np.float64)
        self._obs_index = observation_index(p.n_red, p.n_blue, _ROW)

        # Persistent state and work buffers, allocated once; the step writes into them with out=.
        self._s = np.zeros((_ROW, a, n))
        self._cs = np.zeros((2, a, n))  # cos(yaw), sin(yaw)
        self._inc = np.zeros((_N_INC, a, n))
        self._rot = np.zeros((2, 2, a, n))
        self._pos_ext = None
        if p.n_red != p.n_blue:  # positions plus the sentinel
            self._pos_ext = np.zeros((2, a + 1, n))
            self._pos_ext[:, a] = 1e150
        # Per neighbour slot: rows d2, dx, dy (p_j - p_i) and the flat target index j*N + n.
        m = k_opp + k_mate
        self._nbr = np.zeros((4, a, m, n))
        self._nbr[3] = (nb % a)[:, :, None] * n + np.arange(n)
        self._sq = np.zeros((2, a, m, n))
        self._close = np.zeros((a, max(k_mate, 1), n), dtype=bool)
        self._best = np.zeros((4, a, n))
        self._best_tmp = np.zeros((4, a, n))
        self._better = np.zeros((a, n))
        self._worse = np.zeros((a, n))
        self._tmp2 = np.zeros((2, a, n))
        self._tmp = np.zeros((a, n))
        self._s32 = np.zeros((n, a, _ROW), dtype=np.float32)
        self._t = np.zeros(n, dtype=np.int64)
        self._t_hi = 0  # max(self._t) as a Python int: the truncation check costs no numpy call
        self._returns = np.zeros((a, n))
        # Episode counters: hits, times hit, misses, cooldown fires, shots (block rows _T_HIT..).
        self._cum = np.zeros((_N_BLOCK - _T_HIT, a, n))
        self._never = np.zeros(n, dtype=bool)  # `terminated`: the paper's game has no terminal state
        self._never.flags.writeable = False
        # Geometry of the current state: dmin, dmin^2, flat target, alignment (§5); the next step's
        # chase reference, and the firing geometry when fire_timing == "before_move".
        self._geo: tuple[NDArray[Any], ...] = ()
        self._ready = False
        self._block_shape = (_N_BLOCK, a, n)
        self._n_flat = a * n
        self._fire_before = p.fire_timing == "before_move"
        self._cool_on_shot = p.cooldown_starts_on == "shot"
        # Scalar operands as 0-d arrays: numpy converts those faster than Python floats.
        self._c_dt, self._c_one, self._c_tiny = np.array(p.dt), np.array(1.0), np.array(1e-300)
        self._c_r_hit2, self._c_c_min, self._c_t_cool = (
            np.array(p.r_hit**2),
            np.array(p.c_min),
            np.array(p.t_cool),
        )
        self._c_d_team2, self._c_bdry = np.array(p.d_team**2), np.array(p.boundary_limit)
        self._v = self._make_views()

    # ------------------------------------------------------------------ public API
    @property
    def t(self) -> NDArray[np.int64]:
        """Step counter (N,): steps taken in the current episode."""
        return self._t.copy()

    @property
    def obs(self) -> NDArray[np.float32]:
        """The current observations (N, A, obs_dim) float32."""
        self._need_ready("obs")
        return self._observe()

    @property
    def state(self) -> ArenaState:
        """A copy of the current state and episode bookkeeping (docs/arena-spec.md §11)."""
        self._need_ready("state")
        s, cum = self._s, self._cum

        def ints(x: NDArray[np.float64]) -> NDArray[np.int64]:
            return np.ascontiguousarray(np.rint(x).astype(np.int64).T)

        return ArenaState(
            pos=np.ascontiguousarray(s[STATE_X : STATE_Y + 1].transpose(2, 1, 0)),
            yaw=np.ascontiguousarray(s[STATE_YAW].T),
            speed=np.ascontiguousarray(s[STATE_SPEED].T),
            cooldown=ints(s[_COOL]),
            t=self._t.copy(),
            returns=np.ascontiguousarray(self._returns.T),
            hits=ints(cum[0]),
            times_hit=ints(cum[1]),
            misses=ints(cum[2]),
            shots=ints(cum[4]),
            cooldown_fires=ints(cum[3]),
        )

    def reset(self, seed: int | None = None) -> NDArray[np.float32]:
        """Spawn every arena anew (docs/arena-spec.md §9); returns the observations (N, A, obs_dim).

        A `seed` replaces the generator (reproducible episodes); without one the generator continues.
        Arena k's spawn depends only on the generator and k, not on N (draws are arena-major).
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        p, n, a = self.params, self.n_envs, self.n_agents
        u = self._rng.random((n, 3, a)).transpose(1, 2, 0)  # (3, A, N)
        side = np.where(np.asarray(p.teams) == 0, -1.0, 1.0)[:, None]  # red on the left, blue right
        y_base = np.concatenate([_spread(p.n_red, p.spawn_y_span), _spread(p.n_blue, p.spawn_y_span)])
        yaw_base = np.where(side < 0, 0.0, math.pi)  # facing the other side
        s = self._s
        s[STATE_X] = side * (p.spawn_x_near + (p.spawn_x_far - p.spawn_x_near) * u[0])
        s[STATE_Y] = y_base[:, None] + p.spawn_y_jitter * (2.0 * u[1] - 1.0)
        wrap_angle(yaw_base + p.spawn_yaw_jitter * (2.0 * u[2] - 1.0), out=s[STATE_YAW])
        s[STATE_SPEED] = p.spawn_speed
        s[_COOL] = 0.0
        self._t[:] = 0
        self._t_hi = 0
        self._clear_bookkeeping()
        self._after_state_change()
        return self._observe()

    def set_state(
        self,
        pos: ArrayLike | None = None,
        yaw: ArrayLike | None = None,
        speed: ArrayLike | None = None,
        cooldown: ArrayLike | None = None,
        t: ArrayLike | None = None,
        returns: ArrayLike | None = None,
    ) -> NDArray[np.float32]:
        """Overwrite parts of the state (tests, re-simulation from a bag); returns the observations.

        Each argument is broadcast to its shape - pos (N, A, 2), yaw / speed / cooldown / returns
        (N, A), t (N,) - and validated; a ValueError names the argument and nothing is changed. Fields
        left None keep their values (an arena that was never reset needs pos, yaw and speed; its
        cooldown, t and returns start at 0). dmin(t-1) of the next chase reward is recomputed from the
        new positions (docs/arena-spec.md §7). `returns` overwrites the episode returns so far; the hit
        and miss counters are left alone.
        """
        if not self._ready and (pos is None or yaw is None or speed is None):
            raise ValueError("set_state on an arena that was never reset needs pos, yaw and speed")
        p, n, a = self.params, self.n_envs, self.n_agents
        new_pos = _as_array("pos", pos, (n, a, 2)) if pos is not None else None
        new_yaw = _as_array("yaw", yaw, (n, a)) if yaw is not None else None
        new_speed = _as_array("speed", speed, (n, a)) if speed is not None else None
        new_cool = _as_array("cooldown", cooldown, (n, a)) if cooldown is not None else None
        new_t = _as_array("t", t, (n,)) if t is not None else None
        new_ret = _as_array("returns", returns, (n, a)) if returns is not None else None
        if new_pos is not None and np.any(np.abs(new_pos) > p.half_size):
            raise ValueError(
                f"set_state: pos must lie in [-half_size, half_size] = [-{p.half_size}, {p.half_size}]"
            )
        if new_speed is not None and np.any((new_speed < p.v_min) | (new_speed > p.v_max)):
            raise ValueError(f"set_state: speed must lie in [v_min, v_max] = [{p.v_min}, {p.v_max}]")
        if new_cool is not None and (
            np.any(new_cool != np.rint(new_cool)) or np.any((new_cool < 0) | (new_cool > p.t_cool))
        ):
            raise ValueError(f"set_state: cooldown must be integers in [0, t_cool] = [0, {p.t_cool}]")
        if new_t is not None and (np.any(new_t != np.rint(new_t)) or np.any((new_t < 0) | (new_t > p.t_max))):
            raise ValueError(f"set_state: t must be integers in [0, t_max] = [0, {p.t_max}]")
        s = self._s
        if not self._ready:
            s[_COOL] = 0.0
            self._t[:] = 0
            self._clear_bookkeeping()
        if new_pos is not None:
            s[STATE_X : STATE_Y + 1] = new_pos.transpose(2, 1, 0)
        if new_yaw is not None:
            wrap_angle(new_yaw.T, out=s[STATE_YAW])
        if new_speed is not None:
            s[STATE_SPEED] = new_speed.T
        if new_cool is not None:
            s[_COOL] = new_cool.T
        if new_t is not None:
            self._t[:] = np.rint(new_t).astype(np.int64)
        if new_ret is not None:
            self._returns[:] = new_ret.T
        self._t_hi = int(self._t.max())
        self._after_state_change()
        return self._observe()

    def step(self, actions: ArrayLike) -> StepResult:
        """Advance every arena by one step with `actions` (N, A) ints in [0, 6) (docs/arena-spec.md §2-§8).

        Raises ValueError for a wrong shape, a non-integer dtype or a value outside [0, 6), and
        RuntimeError before reset or once an arena reached t_max; nothing is applied then.
        """
        if not self._ready:
            raise RuntimeError("BatchArena.step: call reset() or set_state() first")
        p = self.params
        if self._t_hi >= p.t_max:
            raise RuntimeError(f"BatchArena.step: the episode reached t_max={p.t_max}; call reset() first")
        act = np.asarray(actions)
        if act.shape != (self.n_envs, self.n_agents) or act.dtype.kind not in "iu":
            raise ValueError(
                f"actions must be integers of shape {(self.n_envs, self.n_agents)}, "
                f"got {act.dtype} {act.shape}"
            )
        # Negative values viewed as unsigned are huge: one reduction checks both ends of the range.
        if act.view(_UNSIGNED[act.itemsize]).max() >= N_ACTIONS:
            bad = act[(act < 0) | (act >= N_ACTIONS)]
            raise ValueError(f"actions must lie in [0, {N_ACTIONS}), got {bad.tolist()[:8]}")

        # (Views of the persistent buffers are prepared in _make_views: at N = 1 even slicing shows.)
        v = self._v
        dmin_before, dmin2_before, target_before, align_before = self._geo
        block = np.empty(self._block_shape)
        (base, chase, align_row, bdry, form, hit, victim, miss, coolfire, shot) = block
        # mode="wrap": the indices are validated; mode="raise" would buffer the output (slow).
        np.take(self._table, act.T, axis=1, out=self._inc, mode="wrap")
        np.greater(v.fire, v.cool, out=shot)  # FIRE with cooldown 0 (cooldown is an integer)

        # --- dynamics (§2): the move uses v(t), psi(t); then yaw and speed change; hard clipping.
        np.multiply(v.speed, self._c_dt, out=v.tmp)
        np.multiply(v.cs, v.tmp, out=v.inc_pos)
        np.add(v.s, v.inc_state, out=v.s)
        np.maximum(v.s, self._lo, out=v.s)
        np.minimum(v.s, self._hi, out=v.s)
        wrap_angle(v.yaw, out=v.yaw, work=v.tmp)
        np.multiply(v.cs, v.cos_d, out=v.rot0)  # (c, s) * cos(d)
        np.multiply(v.cs_rev, v.sin_d, out=v.rot1)  # (s, c) * (-sin(d), sin(d))
        np.add(v.rot0, v.rot1, out=v.cs)

        # --- geometry and shaping terms on the state after the move (§5, §7).
        np.copyto(base, self._c_one)
        dmin, dmin2, target, align = self._geometry(align_row, bdry, form)
        np.subtract(dmin_before, dmin, out=chase)

        # --- firing (§6), judged after the move unless fire_timing == "before_move".
        if self._fire_before:
            dmin2, target, align = dmin2_before, target_before, align_before
        np.less_equal(dmin2, self._c_r_hit2, out=hit)
        np.multiply(hit, shot, out=hit)
        np.greater_equal(align, self._c_c_min, out=v.tmp)
        np.multiply(hit, v.tmp, out=hit)
        np.subtract(shot, hit, out=miss)
        np.subtract(v.fire, shot, out=coolfire)
        np.copyto(
            victim,
            np.bincount(target.ravel(), weights=hit.ravel(), minlength=self._n_flat).reshape(victim.shape),
        )
        # A shot restarts the cooldown (or only a hit, cooldown_starts_on="hit"); it was 0 before.
        np.multiply(shot if self._cool_on_shot else hit, self._c_t_cool, out=v.tmp)
        np.maximum(v.cool, v.tmp, out=v.cool)

        # einsum, not BLAS: a BLAS dot sums in an order that depends on N, and a single arena must
        # give bit-for-bit the rewards it gets as one of N.
        rewards = np.einsum("k,kan->an", self._weights, block[:_N_TERMS])
        self._returns += rewards
        self._cum += block[_T_HIT:]
        self._t += 1
        self._t_hi += 1
        return StepResult(
            self._observe(),
            rewards.T.astype(np.float32),
            self._never,
            self._t >= p.t_max,
            StepInfo(block, target, dmin, self._geo[3]),
        )

    def winner(self) -> NDArray[np.int8]:
        """Per arena WIN_RED (0), WIN_BLUE (1) or DRAW (2) from the returns so far (docs/arena-spec.md §8).

        Red wins iff its summed return exceeds blue's by more than draw_tol, blue iff the reverse.
        """
        red, blue = self.team_returns().T
        margin = red - blue
        tol = self.params.draw_tol
        return np.where(margin > tol, WIN_RED, np.where(margin < -tol, WIN_BLUE, DRAW)).astype(np.int8)

    def team_returns(self) -> NDArray[np.float64]:
        """(N, 2) summed episode returns so far of red and blue."""
        r = self._returns
        return np.stack([r[: self.n_red].sum(axis=0), r[self.n_red :].sum(axis=0)], axis=1)

    # ------------------------------------------------------------------ internals
    def _need_ready(self, what: str) -> None:
        if not self._ready:
            raise RuntimeError(f"BatchArena.{what}: call reset() or set_state() first")

    def _clear_bookkeeping(self) -> None:
        self._returns[:] = 0.0
        self._cum[:] = 0.0

    def _after_state_change(self) -> None:
        """Recompute what is derived from the state: exact cos/sin of the yaw, the geometry."""
        np.cos(self._s[STATE_YAW], out=self._cs[0])
        np.sin(self._s[STATE_YAW], out=self._cs[1])
        scratch = np.empty(self._block_shape)
        self._geometry(scratch[_T_ALIGN], scratch[_T_BDRY], scratch[_T_FORM])
        self._ready = True

    def _observe(self) -> NDArray[np.float32]:
        """Observations (N, A, obs_dim) of the current state: a gather through observation_index."""
        # Transposed float32 copy (N, A, _ROW): the uav-major layout observation_index expects.
        np.copyto(self._s32, self._v.s_nmajor, casting="same_kind")
        return np.take(self._v.s32_flat, self._obs_index, axis=1, mode="wrap")

    def _geometry(
        self, align: NDArray[np.float64], bdry: NDArray[np.float64], form: NDArray[np.float64]
    ) -> tuple[NDArray[Any], ...]:
        """Nearest opponent, alignment, boundary and formation terms of the current state (§5, §7).

        Writes the align, boundary and formation rows (A, N) given; returns and keeps (dmin, dmin^2,
        flat target, alignment).
        """
        v = self._v
        if self._pos_ext is not None:  # unequal teams: positions plus the sentinel
            np.copyto(v.pos_ext_head, v.pos)
        np.take(v.pos_source, self._nb, axis=1, out=v.nbr_vec_flat, mode="wrap")
        np.subtract(v.nbr_vec, v.pos_col, out=v.nbr_vec)  # p_j - p_i
        np.multiply(v.nbr_vec, v.nbr_vec, out=v.sq)
        np.add(v.sq0, v.sq1, out=v.nbr_d2)

        # Nearest opponent: scan the opponent slots in arena order and keep strictly smaller distances
        # (ties go to the lowest arena index). The select is best*(1-b) + q*b with b in {0, 1}: exact,
        # and several times faster than a masked copy.
        best, tmp4, better, worse = v.best, v.best_tmp, v.better, v.worse
        np.copyto(best, v.slots[0])
        for qk in v.slots[1:]:
            np.less(qk[0], v.best_d2, out=better)
            np.subtract(self._c_one, better, out=worse)
            np.multiply(best, worse, out=best)
            np.multiply(qk, better, out=tmp4)
            np.add(best, tmp4, out=best)
        target = v.best_target.astype(np.intp)
        dmin2 = v.best_d2.copy()
        dmin = np.sqrt(dmin2)
        # a_i = cos(psi_i - angle(p_j* - p_i)) = <(cos, sin), p_j* - p_i> / |p_j* - p_i|; 0 if coincident.
        np.multiply(v.best_vec, v.cs, out=v.tmp2)
        np.add(v.tmp2_0, v.tmp2_1, out=align)
        np.maximum(dmin, self._c_tiny, out=v.tmp)
        np.divide(align, v.tmp, out=align)

        np.abs(v.pos, out=v.tmp2)
        np.maximum(v.tmp2_0, v.tmp2_1, out=v.tmp)
        np.greater(v.tmp, self._c_bdry, out=bdry)
        # Formation: any teammate slot closer than d_team (an OR over the slots; np.any(axis=) costs
        # several times more per call).
        if v.mates:
            np.less(v.mates_d2, self._c_d_team2, out=v.close)
            np.copyto(form, v.mates[0])
            for close_k in v.mates[1:]:
                np.logical_or(form, close_k, out=form)
        else:  # one-UAV teams have no formation
            form[...] = 0.0
        self._geo = (dmin, dmin2, target, align)
        return self._geo

    def _make_views(self) -> SimpleNamespace:
        """Named views into the persistent buffers, made once (slicing costs ~0.1 us a time)."""
        s, inc, cs, rot, nbr, best = self._s, self._inc, self._cs, self._rot, self._nbr, self._best
        pos = s[STATE_X : STATE_Y + 1]
        v = SimpleNamespace(
            s=s,
            pos=pos,
            pos_col=pos[:, :, None, :],
            yaw=s[STATE_YAW],
            speed=s[STATE_SPEED],
            cool=s[_COOL],
            inc_pos=inc[STATE_X : STATE_Y + 1],
            inc_state=inc[:_ROW],
            fire=inc[_FIRE],
            cos_d=inc[_COS_D],
            sin_d=inc[_MSIN_D : _PSIN_D + 1],
            cs=cs,
            cs_rev=cs[::-1],
            rot0=rot[0],
            rot1=rot[1],
            nbr_d2=nbr[0],
            nbr_vec=nbr[1:3],
            nbr_vec_flat=nbr[1:3].reshape(2, -1, self.n_envs),
            slots=[nbr[:, :, k] for k in range(self._k_opp)],
            mates_d2=nbr[0, :, self._k_opp :],
            close=self._close,
            mates=[self._close[:, k] for k in range(self._k_mate)],
            sq=self._sq,
            sq0=self._sq[0],
            sq1=self._sq[1],
            best=best,
            best_d2=best[0],
            best_vec=best[1:3],
            best_target=best[3],
            best_tmp=self._best_tmp,
            better=self._better,
            worse=self._worse,
            tmp=self._tmp,
            tmp2=self._tmp2,
            tmp2_0=self._tmp2[0],
            tmp2_1=self._tmp2[1],
            s_nmajor=s.transpose(2, 1, 0),
            s32_flat=self._s32.reshape(self.n_envs, -1),
            pos_source=pos if self._pos_ext is None else self._pos_ext,
            pos_ext_head=None if self._pos_ext is None else self._pos_ext[:, : self.n_agents],
        )
        for name in ("nbr_vec_flat", "s32_flat"):
            assert np.shares_memory(getattr(v, name), nbr if name == "nbr_vec_flat" else self._s32)
        return v


def _spread(k: int, span: float) -> NDArray[np.float64]:
    """k spawn ordinates evenly spaced in [-span, span] (0 for a single UAV)."""
    return np.linspace(-span, span, k) if k > 1 else np.zeros(1)


def _as_array(name: str, value: ArrayLike, shape: tuple[int, ...]) -> NDArray[np.float64]:
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=np.float64), shape)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"set_state: {name} must be numbers broadcastable to {shape}: {exc}") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"set_state: {name} must be finite")
    return arr
