"""N independent arenas stepped in one vectorised call (docs/arena-spec.md §11).

A single arena is `BatchArena(params, n_envs=1)`: there is no second implementation. A step is a fixed
sequence of ~65 whole-array numpy operations, with no Python loop over arenas, UAVs or opponents;
batches larger than `chunk` arenas run that same sequence once per cache-sized chunk (_Engine).

Why the internals look the way they do (none of this is API; `state` returns the documented shapes):
  * Arrays are agent-major with the arena axis last, e.g. (A, N): every ufunc then runs one long
    contiguous inner loop, which is what makes N = 4096 fast; numpy is slow on short inner loops, on
    reductions over a short last axis and on masked copies.
  * At N = 1 the cost is the number of numpy calls and how much each one has to set up: broadcasting
    and dtype casts (a comparison written into a float array) cost two to three plain calls. So the
    per-UAV state is one packed array `_s` (5, A, N) = x, y, yaw, speed, cooldown with bounds of the
    same shape, the effect of each action is one column of a lookup table, the step's bookkeeping is
    one persistent block, and the threshold tests are computed as float "slacks" and turned into 0/1
    by a single comparison.
  * cos/sin of the yaw are carried along and rotated by the turn angle instead of recomputed: float64
    cos/sin cost ~25 ns per value in numpy, a rotation a few additions. They equal cos/sin of the
    stored yaw to about 1e-15; reset() and set_state() recompute them exactly.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

try:  # np.einsum(optimize=False) is a Python wrapper around this; calling it directly saves ~0.7 us
    from numpy._core.multiarray import c_einsum as _einsum
except ImportError:  # pragma: no cover - other numpy layouts: the public function, same arithmetic
    _einsum = np.einsum

from .observation import STATE_SPEED, STATE_X, STATE_Y, STATE_YAW, observation_index, wrap_angle
from .params import DRAW, N_ACTIONS, REWARD_TERMS, WIN_BLUE, WIN_RED, Action, ArenaParams

__all__ = ["ArenaState", "BatchArena", "StepInfo", "StepResult"]

_COOL = 4  # cooldown row of the packed state (after the STATE_* rows shared with observation.py)
_ROW = 5  # rows of the packed state
_OBS_ROWS = 4  # x, y, yaw, speed: what observations read
assert (STATE_X, STATE_Y, STATE_YAW, STATE_SPEED) == (0, 1, 2, 3)  # the packed layout relies on it
# Rows of the action table / increment buffer: the _ROW state increments, then these.
_FIRE = 5  # 1 for FIRE
_FIRE_M1 = 6  # FIRE flag - 1: >= the cooldown iff FIRE with cooldown 0
_COS_D = slice(7, 9)  # cos(d), cos(d): the turn's rotation, twice to match (cos, sin)
_SIN_D = slice(9, 11)  # -sin(d), +sin(d)
_N_INC = 11
_TABLE_FIRST = STATE_YAW  # first row of the increment buffer that comes from the table
# Rows of the per-step block. The five test rows first hold a slack, then (one >= 0 comparison for
# all five) its 0/1 result. The boundary and formation rows hold the complement of the paper's test
# ("not penalised"), which turns their strict tests into >= 0; the reward weights account for it.
(
    _B_BASE,  # 1
    _B_CHASE,  # dmin(before) - dmin(after)
    _B_ALIGN,  # a_i after the move
    _B_NOT_BDRY,  # s_safe*S - max(|x|,|y|) >= 0: not beyond the boundary threshold
    _B_NOT_FORM,  # closest teammate d^2 - d_team^2 >= 0: no teammate too close
    _B_RANGE,  # r_hit^2 - dmin^2 >= 0
    _B_ALIGNED,  # a_i - c_min >= 0
    _B_SHOT,  # (FIRE flag - 1) - cooldown >= 0: FIRE with cooldown 0
    _B_HIT,
    _B_VICTIM,  # hits received
    _B_MISS,
    _B_COOLFIRE,
) = range(12)
_N_BLOCK = 12
_TESTS = slice(_B_NOT_BDRY, _B_SHOT + 1)
_COUNTERS = slice(_B_SHOT, _B_COOLFIRE + 1)  # summed over the episode: shots, hits, victim, misses, cf
# Block row of each REWARD_TERMS entry, in its order (boundary and formation as complements).
_TERM_ROWS = (_B_BASE, _B_CHASE, _B_ALIGN, _B_NOT_BDRY, _B_NOT_FORM, _B_HIT, _B_VICTIM, _B_MISS, _B_COOLFIRE)
_COMPLEMENT_TERMS = (3, 4)  # REWARD_TERMS indices stored as 1 - term
assert len(_TERM_ROWS) == len(REWARD_TERMS)
assert [REWARD_TERMS[k] for k in _COMPLEMENT_TERMS] == ["boundary", "formation"]
_C_SHOTS, _C_HITS, _C_VICTIM, _C_MISSES, _C_COOLFIRES = range(5)  # rows of the episode counters
DEFAULT_CHUNK = 512  # arenas per engine (BatchArena): keeps a step's working set in the caches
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
    callers read one or two, so they are derived lazily from the step's own copy of its buffers.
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
    __slots__ = ("_cache", "_parts")

    def __init__(self, parts: list[tuple[NDArray[Any], ...]]) -> None:
        self._parts = parts  # per engine: (block copy, flat target j*n + k, dmin)
        self._cache: dict[str, NDArray[Any]] | None = None

    def __getitem__(self, key: str) -> NDArray[Any]:
        if self._cache is None:
            self._cache = {}
        elif key in self._cache:
            return self._cache[key]
        if key not in self.KEYS:
            raise KeyError(key)
        pieces = [self._one(key, *part) for part in self._parts]
        value = pieces[0] if len(pieces) == 1 else np.concatenate(pieces, axis=0)
        # Read-only: dmin and the block are the arena's references for the next step.
        value.flags.writeable = False
        self._cache[key] = value
        return value

    @staticmethod
    def _one(key: str, b: NDArray[Any], target_flat: NDArray[np.intp], dmin: NDArray[Any]) -> NDArray[Any]:
        """The value of `key` for one engine's arenas, arena axis first."""
        if key == "terms":
            terms = b[list(_TERM_ROWS)]
            terms[list(_COMPLEMENT_TERMS)] = 1.0 - terms[list(_COMPLEMENT_TERMS)]
            return terms.transpose(2, 1, 0)
        if key == "fired":
            return (b[_B_SHOT] + b[_B_COOLFIRE]).T > 0.0
        if key == "shot":
            return b[_B_SHOT].T > 0.0
        if key == "hits":
            return b[_B_HIT].T > 0.0
        if key == "missed":
            return b[_B_MISS].T > 0.0
        if key == "cooldown_fire":
            return b[_B_COOLFIRE].T > 0.0
        if key == "times_hit":
            return np.rint(b[_B_VICTIM].T).astype(np.int64)
        if key == "target":
            return (target_flat // dmin.shape[-1]).T.astype(np.int64)
        if key == "dmin":
            return dmin.T
        return b[_B_ALIGN].T  # "alignment"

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


def _const(value: float | int, dtype: type = np.float64) -> NDArray[Any]:
    """A 0-d array operand: numpy converts it faster than a Python scalar (this matters at N = 1)."""
    return np.array(value, dtype=dtype)


def _read_only(arr: NDArray[Any]) -> NDArray[Any]:
    arr.flags.writeable = False
    return arr


class _Engine:
    """The buffers and the step of n arenas: one cache-sized chunk of a BatchArena.

    Everything per arena lives here; BatchArena validates input, keeps the step counter and splits
    large batches into engines (docs/arena-spec.md §11).
    """

    def __init__(self, p: ArenaParams, n: int, shared: dict[str, NDArray[Any]]) -> None:
        """`shared`: scratch buffers of engines of the same size. Only the state is per engine, so a
        chunked batch cycles through one cache-sized set of work arrays (that is the point of chunks).
        """
        self.params, self.n_envs, self.n_agents = p, n, p.n_agents
        a = p.n_agents

        def scratch(name: str, shape: tuple[int, ...], dtype: type = np.float64) -> NDArray[Any]:
            if name not in shared:
                shared[name] = np.zeros(shape, dtype=dtype)
            return shared[name]

        # The action table: column = action, rows = increment of each packed-state row (x, y are
        # overwritten with the velocity every step), the FIRE flag, and the rotation by the turn.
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
        table[_FIRE_M1] = table[_FIRE] - 1.0
        table[_COS_D] = np.cos(dpsi)
        table[_SIN_D] = [-np.sin(dpsi), np.sin(dpsi)]
        self._table = table[_TABLE_FIRST:]  # x and y are not looked up
        hs = p.half_size
        self._lo = scratch("lo", (_ROW, a, n))
        self._hi = scratch("hi", (_ROW, a, n))
        self._lo[...] = np.array([-hs, -hs, -np.inf, p.v_min, 0.0])[:, None, None]
        self._hi[...] = np.array([hs, hs, np.inf, p.v_max, np.inf])[:, None, None]

        # Neighbour slots: for UAV i, NB[i] lists its K opponents then its T teammates in arena order
        # (K = larger team size, T = K - 1). With unequal teams the missing slots point at a sentinel
        # "UAV" A placed 1e150 away, which is never the nearest and never too close.
        team = np.asarray(p.teams)
        k_opp = max(p.n_red, p.n_blue)
        k_mate = k_opp - 1
        m = k_opp + k_mate
        nb = np.full((a, m), a, dtype=np.intp)
        for i in range(a):
            opps = np.flatnonzero(team != team[i])
            mates = np.flatnonzero((team == team[i]) & (np.arange(a) != i))
            nb[i, : len(opps)] = opps
            nb[i, k_opp : k_opp + len(mates)] = mates
        self._k_opp, self._k_mate = k_opp, k_mate
        self._nb = nb.ravel()
        self._pos_ext = None
        if p.n_red != p.n_blue:  # positions plus the sentinel
            self._pos_ext = scratch("pos_ext", (2, a + 1, n))
            self._pos_ext[:, a] = 1e150
        # Per neighbour slot: rows d2, dx, dy (p_j - p_i) and the flat target index j*N + n.
        self._nbr = scratch("nbr", (4, a, m, n))
        self._nbr[3] = (nb % a)[:, :, None] * n + np.arange(n)
        self._sq = scratch("sq", (2, a, m, n))
        # Nearest-opponent search (see _geometry): packed keys and the gather of the winning slot.
        key_bits = max(1, (k_opp - 1).bit_length())
        self._c_key_mask = _const(~((1 << key_bits) - 1), np.int64)
        self._c_key_low = _const((1 << key_bits) - 1, np.int64)
        self._slot_ids = np.arange(k_opp, dtype=np.int64)[None, :, None]
        self._key = scratch("key", (a, k_opp, n), np.int64)
        self._kmin = scratch("kmin", (a, n), np.int64)
        # Flat index of slot 0 of UAV i, arena n, in one row of _nbr: (i*M)*N + n; slot k adds k*N.
        self._slot_base = (np.arange(a)[:, None] * m * n + np.arange(n)).astype(np.int64)
        self._c_n = _const(n, np.int64)
        self._best = scratch("best", (4, a, n))

        # The per-engine state (the rest above and below is shared scratch); the step writes with out=.
        self._s = np.zeros((_ROW, a, n))
        # cos(yaw), sin(yaw), cos(yaw) again: rows [1:3] are (sin, cos), the partner the rotation needs.
        self._cs3 = np.zeros((3, a, n))
        self._inc = scratch("inc", (_N_INC, a, n))
        self._rot = scratch("rot", (2, 2, a, n))
        self._block = scratch("block", (_N_BLOCK, a, n))
        self._block[_B_BASE] = 1.0
        self._tmp2 = scratch("tmp2", (2, a, n))
        self._tmp = scratch("tmp", (a, n))
        self._s32 = scratch("s32", (n, a, _OBS_ROWS), np.float32)
        # w_b * boundary = w_b - w_b * (1 - boundary): complements move their weight into the base.
        w = np.asarray(p.reward_weights, dtype=np.float64)
        self._weights = np.zeros(_N_BLOCK)
        self._weights[list(_TERM_ROWS)] = w
        for k in _COMPLEMENT_TERMS:
            self._weights[_TERM_ROWS[k]] = -w[k]
        self._weights[_B_BASE] = w[0] + w[list(_COMPLEMENT_TERMS)].sum()
        self._c_zero = _const(0.0)
        self._obs_index = observation_index(p.n_red, p.n_blue, _OBS_ROWS)
        self._returns = np.zeros((a, n))
        self._cum = np.zeros((_COUNTERS.stop - _COUNTERS.start, a, n))  # episode counters
        # Geometry of the current state: dmin, dmin^2, flat target, alignment (§5); the next step's
        # chase reference, and the firing geometry when fire_timing == "before_move".
        self._geo: tuple[NDArray[Any], ...] = ()
        self._fire_before = p.fire_timing == "before_move"
        self._cool_on_shot = p.cooldown_starts_on == "shot"
        self._c_dt, self._c_tiny = _const(p.dt), _const(1e-300)
        self._c_r_hit2, self._c_c_min, self._c_t_cool = _const(p.r_hit**2), _const(p.c_min), _const(p.t_cool)
        self._c_d_team2, self._c_bdry = _const(p.d_team**2), _const(p.boundary_limit)
        self._views = self._make_views()

    def step(
        self,
        act: NDArray[np.integer],
        obs_out: NDArray[np.float32] | None,
        rew_out: NDArray[np.float32] | None,
    ) -> tuple[NDArray[Any], ...]:
        """One step of validated actions (n, A); returns (obs, rewards float32 (n, A), block, target, dmin).

        obs and rewards are written into obs_out / rew_out when given (rows of the batch's outputs).
        """
        # Views of the persistent buffers were made once (_make_views): at N = 1 even slicing shows.
        (s, lo, hi, yaw, speed, cool, inc_from_table, inc_pos, inc_state, fire, fire_m1, cos_d, sin_d, cs, sc, cs0,
         cs2, rot0, rot1, tmp, block, chase, align, tests, rng_slack, aln_slack, shot, hit, victim, miss,
         coolfire, counters) = self._views  # fmt: skip
        dmin_before, dmin2_before, target_before, align_before = self._geo

        # mode="wrap": the indices are validated; mode="raise" would buffer the output (slow).
        np.take(self._table, act.T, axis=1, out=inc_from_table, mode="wrap")
        np.subtract(fire_m1, cool, out=shot)  # >= 0 iff FIRE with cooldown 0 (tested below)

        # --- dynamics (§2): the move uses v(t), psi(t); then yaw and speed change; hard clipping.
        np.multiply(speed, self._c_dt, out=tmp)
        np.multiply(cs, tmp, out=inc_pos)
        np.add(s, inc_state, out=s)
        np.maximum(s, lo, out=s)
        np.minimum(s, hi, out=s)
        wrap_angle(yaw, out=yaw, work=tmp)
        np.multiply(cs, cos_d, out=rot0)  # (c, s) * cos(d)
        np.multiply(sc, sin_d, out=rot1)  # (s, c) * (-sin(d), sin(d))
        np.add(rot0, rot1, out=cs)
        np.copyto(cs2, cs0)

        # --- geometry and shaping terms on the state after the move (§5, §7).
        dmin, dmin2, target = self._geometry(block)
        np.subtract(dmin_before, dmin, out=chase)

        # --- firing (§6), judged after the move unless fire_timing == "before_move".
        if self._fire_before:
            dmin2_f, target_f, align_f = dmin2_before, target_before, align_before
        else:
            dmin2_f, target_f, align_f = dmin2, target, align
        np.subtract(self._c_r_hit2, dmin2_f, out=rng_slack)
        np.subtract(align_f, self._c_c_min, out=aln_slack)
        np.greater_equal(tests, self._c_zero, out=tests)  # boundary .. shot: all five tests at once
        np.multiply(shot, rng_slack, out=hit)
        np.multiply(hit, aln_slack, out=hit)
        np.subtract(shot, hit, out=miss)
        np.subtract(fire, shot, out=coolfire)
        np.copyto(
            victim,
            np.bincount(target_f.ravel(), weights=hit.ravel(), minlength=victim.size).reshape(victim.shape),
        )
        # A shot restarts the cooldown (or only a hit, cooldown_starts_on="hit"); it was 0 before.
        np.multiply(shot if self._cool_on_shot else hit, self._c_t_cool, out=tmp)
        np.maximum(cool, tmp, out=cool)

        # einsum, not BLAS: a BLAS dot sums in an order that depends on N, and a single arena must
        # give bit-for-bit the rewards it gets as one of N.
        rewards = _einsum("k,kan->an", self._weights, block)
        np.add(self._returns, rewards, out=self._returns)
        np.add(self._cum, counters, out=self._cum)
        snapshot = block.copy()
        self._geo = (dmin, dmin2, target, snapshot[_B_ALIGN])
        if rew_out is None:
            rew_out = rewards.T.astype(np.float32)
        else:
            np.copyto(rew_out, rewards.T, casting="same_kind")
        return self.observe(obs_out), rew_out, snapshot, target_f, dmin

    def after_state_change(self) -> None:
        """Recompute what is derived from the state: exact cos/sin of the yaw, the geometry."""
        yaw = self._s[STATE_YAW]
        np.cos(yaw, out=self._cs3[0])
        np.sin(yaw, out=self._cs3[1])
        np.cos(yaw, out=self._cs3[2])
        scratch = np.zeros((_N_BLOCK, self.n_agents, self.n_envs))
        dmin, dmin2, target = self._geometry(scratch)
        self._geo = (dmin, dmin2, target, scratch[_B_ALIGN])

    def observe(self, out: NDArray[np.float32] | None = None) -> NDArray[np.float32]:
        """Observations (n, A, obs_dim) of the current state: a gather through observation_index."""
        # Transposed float32 copy (n, A, 4) of x, y, yaw, speed: the layout observation_index expects.
        np.copyto(self._s32, self._s_nmajor, casting="same_kind")
        return np.take(self._s32_flat, self._obs_index, axis=1, mode="wrap", out=out)

    def _geometry(self, block: NDArray[np.float64]) -> tuple[NDArray[Any], ...]:
        """Nearest opponent, alignment, boundary and formation slacks of the current state (§5, §7).

        Writes the align row and the boundary / formation slacks of `block`; returns (dmin, dmin^2,
        flat target j*N + n), fresh arrays.
        """
        (pos, pos_col, pos_source, pos_ext_head, nbr_vec_flat, nbr_vec, sq, sq0, sq1, nbr_d2, opp_bits, key,
         kmin, nbr_rows, best, best_d2, best_vec, best_target, cs, tmp, tmp2, tmp2_0, tmp2_1,
         mates_d2) = self._geo_views  # fmt: skip
        if pos_ext_head is not None:  # unequal teams: positions plus the sentinel
            np.copyto(pos_ext_head, pos)
        np.take(pos_source, self._nb, axis=1, out=nbr_vec_flat, mode="wrap")
        np.subtract(nbr_vec, pos_col, out=nbr_vec)  # p_j - p_i
        np.multiply(nbr_vec, nbr_vec, out=sq)
        np.add(sq0, sq1, out=nbr_d2)

        # Nearest opponent j*: an argmin over the K opponent slots in one pass, without a Python loop
        # or a masked copy. Non-negative float64s order like their int64 bit patterns, so the slot
        # number written into the lowest bits of each squared distance makes the minimum key carry
        # its argmin (ties, and distances within 2^bits ulp of each other, go to the lowest slot =
        # the lowest arena index). The winning slot's exact d2, dx, dy, target are then gathered.
        np.bitwise_and(opp_bits, self._c_key_mask, out=key)
        np.bitwise_or(key, self._slot_ids, out=key)
        np.minimum.reduce(key, axis=1, out=kmin)
        np.bitwise_and(kmin, self._c_key_low, out=kmin)
        np.multiply(kmin, self._c_n, out=kmin)
        np.add(kmin, self._slot_base, out=kmin)
        np.take(nbr_rows, kmin, axis=1, out=best, mode="wrap")
        target = best_target.astype(np.intp)
        dmin2 = best_d2.copy()
        dmin = np.sqrt(dmin2)
        # a_i = cos(psi_i - angle(p_j* - p_i)) = <(cos, sin), p_j* - p_i> / |p_j* - p_i|; 0 if coincident.
        align = block[_B_ALIGN]
        np.multiply(best_vec, cs, out=tmp2)
        np.add(tmp2_0, tmp2_1, out=align)
        np.maximum(dmin, self._c_tiny, out=tmp)
        np.divide(align, tmp, out=align)
        # Slacks of "not beyond the boundary" s_safe*S - max(|x|, |y|) and "no teammate too close"
        # (closest teammate's d^2) - d_team^2: the tests are ">= 0" (step()).
        np.abs(pos, out=tmp2)
        np.maximum(tmp2_0, tmp2_1, out=tmp)
        np.subtract(self._c_bdry, tmp, out=block[_B_NOT_BDRY])
        if self._k_mate:
            np.minimum.reduce(mates_d2, axis=1, out=tmp)
            np.subtract(tmp, self._c_d_team2, out=block[_B_NOT_FORM])
        else:  # one-UAV teams have no formation
            block[_B_NOT_FORM] = 1.0
        return dmin, dmin2, target

    def _make_views(self) -> tuple[NDArray[Any], ...]:
        """Views into the persistent buffers, made once (slicing costs ~0.1 us a time)."""
        s, inc, cs3, rot, nbr, best, b = (
            self._s,
            self._inc,
            self._cs3,
            self._rot,
            self._nbr,
            self._best,
            self._block,
        )
        pos = s[STATE_X : STATE_Y + 1]
        self._s_nmajor = s[:_OBS_ROWS].transpose(2, 1, 0)
        self._s32_flat = self._s32.reshape(self.n_envs, -1)
        nbr_vec_flat = nbr[1:3].reshape(2, -1, self.n_envs)
        nbr_rows = nbr.reshape(4, -1)
        for view, base in ((nbr_vec_flat, nbr), (nbr_rows, nbr), (self._s32_flat, self._s32)):
            assert np.shares_memory(view, base)  # reshape made a view, not a copy
        self._geo_views = (
            pos,
            pos[:, :, None, :],
            pos if self._pos_ext is None else self._pos_ext,
            None if self._pos_ext is None else self._pos_ext[:, : self.n_agents],
            nbr_vec_flat,
            nbr[1:3],
            self._sq,
            self._sq[0],
            self._sq[1],
            nbr[0],
            nbr[0, :, : self._k_opp].view(np.int64),
            self._key,
            self._kmin,
            nbr_rows,
            best,
            best[0],
            best[1:3],
            best[3],
            cs3[0:2],
            self._tmp,
            self._tmp2,
            self._tmp2[0],
            self._tmp2[1],
            nbr[0, :, self._k_opp :],
        )
        return (
            s,
            self._lo,
            self._hi,
            s[STATE_YAW],
            s[STATE_SPEED],
            s[_COOL],
            inc[_TABLE_FIRST:],
            inc[STATE_X : STATE_Y + 1],
            inc[:_ROW],
            inc[_FIRE],
            inc[_FIRE_M1],
            inc[_COS_D],
            inc[_SIN_D],
            cs3[0:2],
            cs3[1:3],
            cs3[0],
            cs3[2],
            rot[0],
            rot[1],
            self._tmp,
            b,
            b[_B_CHASE],
            b[_B_ALIGN],
            b[_TESTS],
            b[_B_RANGE],
            b[_B_ALIGNED],
            b[_B_SHOT],
            b[_B_HIT],
            b[_B_VICTIM],
            b[_B_MISS],
            b[_B_COOLFIRE],
            b[_COUNTERS],
        )


class BatchArena:
    """N independent arenas of `params` (docs/arena-spec.md).

    Call `reset()` (or `set_state()` with positions, yaw and speed) before the first `step()`. All
    randomness (only the spawn) comes from one `np.random.Generator`: `seed` here or in `reset` makes
    episodes reproducible.

    `chunk`: arenas per engine. Batches larger than this are stepped as consecutive chunks of the same
    code, because beyond ~1000 arenas the step's ~20 MB working set falls out of the CPU caches and
    throughput per arena drops by a third (measured; docs/arena-spec.md §14). The results do not
    depend on it (tested bit for bit); None = one chunk.
    """

    def __init__(
        self,
        params: ArenaParams | None = None,
        n_envs: int = 1,
        seed: int | None = None,
        chunk: int | None = DEFAULT_CHUNK,
    ) -> None:
        self.params = p = params if params is not None else ArenaParams()
        if not isinstance(p, ArenaParams):
            raise ValueError(f"params must be an ArenaParams, got {type(p).__name__}")
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ValueError(f"n_envs must be an int >= 1, got {n_envs!r}")
        if chunk is not None and (
            isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1
        ):
            raise ValueError(f"chunk must be None or an int >= 1, got {chunk!r}")
        self.n_envs = n = int(n_envs)
        self.n_agents = a = p.n_agents
        self.n_red = p.n_red
        self.obs_dim = p.obs_dim
        self._rng = np.random.default_rng(seed)
        size = n if chunk is None else int(chunk)
        self._slices = [slice(lo, min(lo + size, n)) for lo in range(0, n, size)]
        shared: dict[int, dict[str, NDArray[Any]]] = {}  # scratch buffers per engine size
        self._engines = [
            _Engine(p, sl.stop - sl.start, shared.setdefault(sl.stop - sl.start, {})) for sl in self._slices
        ]
        # Step counter: t = _t0 + _k. _k is a Python int, so counting and the truncation test cost no
        # numpy call; _t0 is what reset()/set_state() set.
        self._t0 = np.zeros(n, dtype=np.int64)
        self._k = 0
        self._t_lo = self._t_hi = 0  # min / max of _t0
        self._all_false = _read_only(np.zeros(n, dtype=bool))  # also `terminated`: never True
        self._all_true = _read_only(np.ones(n, dtype=bool))
        self._ready = False
        self._act_shape = (n, a)

    # ------------------------------------------------------------------ public API
    @property
    def t(self) -> NDArray[np.int64]:
        """Step counter (N,): steps taken in the current episode."""
        return self._t0 + self._k

    @property
    def obs(self) -> NDArray[np.float32]:
        """The current observations (N, A, obs_dim) float32."""
        self._need_ready("obs")
        return self._cat([e.observe() for e in self._engines])

    @property
    def state(self) -> ArenaState:
        """A copy of the current state and episode bookkeeping (docs/arena-spec.md §11)."""
        self._need_ready("state")
        s = self._cat([e._s for e in self._engines], axis=2)
        cum = self._cat([e._cum for e in self._engines], axis=2)
        returns = self._cat([e._returns for e in self._engines], axis=1)

        def ints(x: NDArray[np.float64]) -> NDArray[np.int64]:
            return np.ascontiguousarray(np.rint(x).astype(np.int64).T)

        return ArenaState(
            pos=np.ascontiguousarray(s[STATE_X : STATE_Y + 1].transpose(2, 1, 0)),
            yaw=np.ascontiguousarray(s[STATE_YAW].T),
            speed=np.ascontiguousarray(s[STATE_SPEED].T),
            cooldown=ints(s[_COOL]),
            t=self.t,
            returns=np.ascontiguousarray(returns.T),
            hits=ints(cum[_C_HITS]),
            times_hit=ints(cum[_C_VICTIM]),
            misses=ints(cum[_C_MISSES]),
            shots=ints(cum[_C_SHOTS]),
            cooldown_fires=ints(cum[_C_COOLFIRES]),
        )

    def packed_state(self, out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """x, y, yaw, speed of every UAV (N, A, 4) float64, the observation's packed layout
        (observation.STATE_*): the part of `state` a step's observation needs, without its other copies
        (the batched arena node publishes it every step). Written into `out` when given."""
        self._need_ready("packed_state")
        if out is None:
            out = np.empty((self.n_envs, self.n_agents, _OBS_ROWS))
        for e, sl in zip(self._engines, self._slices, strict=True):
            out[sl] = e._s_nmajor
        return out

    @property
    def cooldown(self) -> NDArray[np.int64]:
        """(N, A) cooldowns (what a pilot needs each step, cheaper than `state`)."""
        return self._cat([np.rint(e._s[_COOL].T).astype(np.int64) for e in self._engines])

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
        s = np.zeros((_ROW, a, n))
        s[STATE_X] = side * (p.spawn_x_near + (p.spawn_x_far - p.spawn_x_near) * u[0])
        s[STATE_Y] = y_base[:, None] + p.spawn_y_jitter * (2.0 * u[1] - 1.0)
        wrap_angle(yaw_base + p.spawn_yaw_jitter * (2.0 * u[2] - 1.0), out=s[STATE_YAW])
        s[STATE_SPEED] = p.spawn_speed
        s[_COOL] = 0.0
        for e, sl in zip(self._engines, self._slices, strict=True):
            e._s[...] = s[..., sl]
            e._returns[...] = 0.0
            e._cum[...] = 0.0
            e.after_state_change()
        self._set_t(np.zeros(n, dtype=np.int64))
        self._ready = True
        return self.obs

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
        if not self._ready:
            self._set_t(np.zeros(n, dtype=np.int64))
        for e, sl in zip(self._engines, self._slices, strict=True):
            s = e._s
            if not self._ready:
                s[_COOL] = 0.0
                e._returns[...] = 0.0
                e._cum[...] = 0.0
            if new_pos is not None:
                s[STATE_X : STATE_Y + 1] = new_pos[sl].transpose(2, 1, 0)
            if new_yaw is not None:
                wrap_angle(new_yaw[sl].T, out=s[STATE_YAW])
            if new_speed is not None:
                s[STATE_SPEED] = new_speed[sl].T
            if new_cool is not None:
                s[_COOL] = new_cool[sl].T
            if new_ret is not None:
                e._returns[...] = new_ret[sl].T
            e.after_state_change()
        if new_t is not None:
            self._set_t(np.rint(new_t).astype(np.int64))
        self._ready = True
        return self.obs

    def step(self, actions: ArrayLike) -> StepResult:
        """Advance every arena by one step with `actions` (N, A) ints in [0, 6) (docs/arena-spec.md §2-§8).

        Raises ValueError for a wrong shape, a non-integer dtype or a value outside [0, 6), and
        RuntimeError before reset or once an arena reached t_max; nothing is applied then.
        """
        if not self._ready:
            raise RuntimeError("BatchArena.step: call reset() or set_state() first")
        t_max = self.params.t_max
        if self._t_hi + self._k >= t_max:
            raise RuntimeError(f"BatchArena.step: the episode reached t_max={t_max}; call reset() first")
        act = np.asarray(actions)
        if act.shape != self._act_shape or act.dtype.kind not in "iu":
            raise ValueError(
                f"actions must be integers of shape {self._act_shape}, got {act.dtype} {act.shape}"
            )
        # Negative values viewed as unsigned are huge: one reduction checks both ends of the range.
        if act.view(_UNSIGNED[act.itemsize]).max() >= N_ACTIONS:
            bad = act[(act < 0) | (act >= N_ACTIONS)]
            raise ValueError(f"actions must lie in [0, {N_ACTIONS}), got {bad.tolist()[:8]}")

        if len(self._engines) == 1:
            obs, rewards, block, target, dmin = self._engines[0].step(act, None, None)
            parts = [(block, target, dmin)]
        else:
            obs = np.empty((self.n_envs, self.n_agents, self.obs_dim), dtype=np.float32)
            rewards = np.empty((self.n_envs, self.n_agents), dtype=np.float32)
            parts = [
                e.step(act[sl], obs[sl], rewards[sl])[2:]
                for e, sl in zip(self._engines, self._slices, strict=True)
            ]
        self._k += 1
        if self._t_hi + self._k < t_max:
            truncated = self._all_false
        elif self._t_lo + self._k >= t_max:
            truncated = self._all_true
        else:
            truncated = _read_only(self.t >= t_max)
        return StepResult(obs, rewards, self._all_false, truncated, StepInfo(parts))

    def shot_test(
        self, packed: NDArray[np.float64] | None = None
    ) -> tuple[NDArray[np.bool_], NDArray[np.int64]]:
        """The step's firing test (§6) on the current state: (in_cone (N, A) bool: a shot judged on this
        state hits, target (N, A): each UAV's nearest opponent, the one it would hit).

        For readers that see states but no hit counters (the live viewer on ArenaStateBatch): the test on
        the state a shot was judged on (the state after its step; before it with fire_timing
        "before_move"). The same geometry and slack tests as `step`, so the same answer. `packed` (N, A, 4)
        in packed_state's layout (a published state) first becomes the arena's x, y, yaw and speed,
        unvalidated (set_state's checks cost several times the test; a published state passed them), with
        cooldown, t, returns and counters left alone (an arena that was reset or set_state before).
        """
        self._need_ready("shot_test")
        if packed is not None:
            if np.shape(packed) != (self.n_envs, self.n_agents, _OBS_ROWS):
                raise ValueError(f"shot_test: packed must be ({self.n_envs}, {self.n_agents}, 4)")
            for e, sl in zip(self._engines, self._slices, strict=True):
                e._s[:_OBS_ROWS] = packed[sl].transpose(2, 1, 0)
                e.after_state_change()
        cones, targets = [], []
        for e in self._engines:
            _dmin, dmin2, target, align = e._geo
            in_cone = (e._c_r_hit2 - dmin2 >= 0.0) & (align - e._c_c_min >= 0.0)
            cones.append(in_cone.T)
            targets.append((target // e.n_envs).T.astype(np.int64))
        return self._cat(cones), self._cat(targets)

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
        r = self._cat([e._returns for e in self._engines], axis=1)
        return np.stack([r[: self.n_red].sum(axis=0), r[self.n_red :].sum(axis=0)], axis=1)

    # ------------------------------------------------------------------ internals
    def _need_ready(self, what: str) -> None:
        if not self._ready:
            raise RuntimeError(f"BatchArena.{what}: call reset() or set_state() first")

    def _set_t(self, t0: NDArray[np.int64]) -> None:
        self._t0 = t0
        self._k = 0
        self._t_lo, self._t_hi = int(t0.min()), int(t0.max())

    @staticmethod
    def _cat(parts: list[NDArray[Any]], axis: int = 0) -> NDArray[Any]:
        return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=axis)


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
