"""A deliberately naive, loop-per-UAV transcription of docs/arena-spec.md, used only as a test oracle.

It shares nothing with the vectorised core except the parameters: every formula is written out again
from the spec (trigonometry where the core uses dot products, Python loops where it uses arrays), so
an agreement between the two over random episodes checks the core's vectorisation, not a copy of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from uav_duel_sim.core.params import ArenaParams


@dataclass
class RefState:
    pos: list[list[float]]
    yaw: list[float]
    speed: list[float]
    cooldown: list[int]
    returns: list[float] = field(default_factory=list)


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def nearest(p: ArenaParams, pos: list[list[float]], i: int) -> tuple[int, float]:
    """(j*, dmin): nearest opponent of i, ties to the lowest index."""
    team = p.teams
    best_j, best_d = -1, math.inf
    for j in range(p.n_agents):
        if team[j] == team[i]:
            continue
        d = math.hypot(pos[j][0] - pos[i][0], pos[j][1] - pos[i][1])
        if d < best_d:
            best_j, best_d = j, d
    return best_j, best_d


def alignment(pos: list[list[float]], yaw: float, i: int, j: int) -> float:
    dx, dy = pos[j][0] - pos[i][0], pos[j][1] - pos[i][1]
    if dx == 0.0 and dy == 0.0:
        return 0.0
    return math.cos(yaw - math.atan2(dy, dx))


def ref_step(p: ArenaParams, st: RefState, actions: list[int]) -> tuple[RefState, list[float], dict]:
    """One step of the spec; returns the new state, the rewards and the events."""
    a_n = p.n_agents
    turn = p.omega_max * p.dt if p.omega_mode == "rate" else p.omega_max
    s = p.half_size
    new_pos, new_yaw, new_speed = [], [], []
    for i in range(a_n):
        x = min(max(st.pos[i][0] + st.speed[i] * math.cos(st.yaw[i]) * p.dt, -s), s)
        y = min(max(st.pos[i][1] + st.speed[i] * math.sin(st.yaw[i]) * p.dt, -s), s)
        dpsi = {1: turn, 2: -turn}.get(actions[i], 0.0)
        dv = {3: p.a_max, 4: -p.a_max}.get(actions[i], 0.0)
        new_pos.append([x, y])
        new_yaw.append(wrap(st.yaw[i] + dpsi))
        new_speed.append(min(max(st.speed[i] + dv, p.v_min), p.v_max))

    fire_pos, fire_yaw = (st.pos, st.yaw) if p.fire_timing == "before_move" else (new_pos, new_yaw)
    rewards = [0.0] * a_n
    hits = [False] * a_n
    times_hit = [0] * a_n
    shots = [False] * a_n
    misses = [False] * a_n
    cool_fire = [False] * a_n
    new_cool = []
    for i in range(a_n):
        _, d_old = nearest(p, st.pos, i)
        j_new, d_new = nearest(p, new_pos, i)
        r = p.reward_base
        r += p.reward_chase_gain * (d_old - d_new)
        r += p.reward_align_gain * alignment(new_pos, new_yaw[i], i, j_new)
        if max(abs(new_pos[i][0]), abs(new_pos[i][1])) > p.s_safe * p.half_size:
            r += p.reward_boundary
        for k in range(a_n):
            mate = k != i and p.teams[k] == p.teams[i]
            if mate and math.hypot(new_pos[k][0] - new_pos[i][0], new_pos[k][1] - new_pos[i][1]) < p.d_team:
                r += p.reward_formation
                break
        rewards[i] = r
        cool = st.cooldown[i]
        if actions[i] == 5 and cool == 0:
            shots[i] = True
            j, d = nearest(p, fire_pos, i)
            if d <= p.r_hit and alignment(fire_pos, fire_yaw[i], i, j) >= p.c_min:
                hits[i] = True
                times_hit[j] += 1
            else:
                misses[i] = True
        elif actions[i] == 5:
            cool_fire[i] = True
        starts = shots[i] if p.cooldown_starts_on == "shot" else hits[i]
        new_cool.append(p.t_cool if starts else max(cool - 1, 0))
    for i in range(a_n):
        rewards[i] += p.reward_hit * hits[i] + p.reward_victim * times_hit[i]
        rewards[i] += p.reward_miss * misses[i] + p.reward_cooldown_fire * cool_fire[i]
    events = {
        "hits": hits,
        "times_hit": times_hit,
        "shot": shots,
        "missed": misses,
        "cooldown_fire": cool_fire,
    }
    returns = [r0 + r for r0, r in zip(st.returns or [0.0] * a_n, rewards, strict=True)]
    return RefState(new_pos, new_yaw, new_speed, new_cool, returns), rewards, events


def single_arena(pos, yaw, speed, cooldown=0, params: ArenaParams | None = None):  # type: ignore[no-untyped-def]
    """A one-arena BatchArena in an explicit state (lists per UAV, arena order)."""
    import numpy as np

    from uav_duel_sim.core.arena import BatchArena

    arena = BatchArena(params or ArenaParams(), n_envs=1)
    arena.set_state(
        pos=np.asarray(pos, dtype=float)[None],
        yaw=np.asarray(yaw, dtype=float)[None],
        speed=np.broadcast_to(np.asarray(speed, dtype=float), (len(pos),))[None],
        cooldown=np.broadcast_to(np.asarray(cooldown), (len(pos),))[None],
    )
    return arena


def step1(arena, actions):  # type: ignore[no-untyped-def]
    """Step a one-arena BatchArena with a list of actions; returns the StepResult."""
    import numpy as np

    return arena.step(np.asarray(actions, dtype=np.int64)[None])
