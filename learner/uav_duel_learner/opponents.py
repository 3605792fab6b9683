"""Who red plays against: fixed pilots, frozen policy files, a schedule of them, and a pool of past selves.

A `TeamPolicy` is obs (E, K, O) -> actions (E, K) for one team of K UAVs in E arenas. Every opponent the
trainers, the evaluation and the experiments use is one:

- `pilot_policy(name)`: a fixed pilot of the core (`core.pilots.PILOTS`: random, scripted, idle, flee, circle,
  turret, evader; docs/arena-spec.md §10);
- `file_policy(path)` / `actors_policy(actors)`: trained actors, flown raw or in the mirror-image game
  (`mirrored=True`, what a red-trained team needs to fly blue; docs/arena-spec.md §4), greedy or sampled;
- `OpponentMix`: the E arenas of one rollout split between several opponents by weight;
- `Curriculum`: phases of mixes by episode count (random first, then scripted, then scripted and past
  selves), the beyond-paper schedule of docs/learner.md "Opponents as a schedule";
- `SelfPlayPool`: frozen snapshots of the learner, chosen by prioritised fictitious self-play (PFSP, the
  AlphaStar rule: members the learner beats least are played most), rated with the league's Bradley-Terry
  fit (`ratings.elo_ratings`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uav_duel_agents.policy_file import flight_of
from uav_duel_sim.core.features import RAW, FeatureSpec
from uav_duel_sim.core.observation import mirror_observations, mirror_slot
from uav_duel_sim.core.params import ArenaParams
from uav_duel_sim.core.schedule import Phase, ScheduleState, assignments, split_counts

from .config import MIRRORED_PREFIX, POLICY_PREFIX, SELF_PLAY

log = logging.getLogger(__name__)

#: A team policy: (obs (E, K, O), rng, cooldown (E, K) or None) -> actions (E, K). The cooldown is the UAVs'
#: own weapon state (the core's pilots use it: the random pilot never fires while cooling down).
TeamPolicy = Callable[[np.ndarray, np.random.Generator, "np.ndarray | None"], np.ndarray]


def pilot_policy(name: str, params: ArenaParams | None = None) -> TeamPolicy:
    """A fixed pilot of the core (a name of `core.pilots.PILOTS`) as a TeamPolicy."""
    from uav_duel_sim.core.pilots import PILOTS

    if name not in PILOTS:
        raise ValueError(f"opponent: unknown pilot {name!r} (have {sorted(PILOTS)})")
    pilot = PILOTS[name]

    def act(obs: np.ndarray, rng: np.random.Generator, cooldown: np.ndarray | None = None) -> np.ndarray:
        return np.asarray(pilot(obs, rng, params, cooldown=cooldown), dtype=np.int64)

    return act


def actors_policy(
    actors: Sequence[Any],
    greedy: bool = True,
    mirrored: bool = False,
    params: ArenaParams | None = None,
    tau: float = 1.0,
) -> TeamPolicy:
    """NumpyActors as a TeamPolicy: UAV k flies actor k (cycling if fewer) on its observation as is, or,
    `mirrored`, in the game turned by 180 degrees with UAV k flying actor K-1-k (exactly as red flew it; one
    actor per UAV of the team it flies). Sampled actions use softmax(logits / tau)."""
    actors = list(actors)
    if mirrored:
        p = params or ArenaParams()
        n_team, n_opp = p.n_blue, p.n_red
        if len(actors) != n_team:
            raise ValueError(f"has {len(actors)} actors, the mirrored team needs {n_team}")

    def act(obs: np.ndarray, rng: np.random.Generator, cooldown: np.ndarray | None = None) -> np.ndarray:
        k_all = obs.shape[1]
        if mirrored:
            obs = mirror_observations(obs, n_team, n_opp)
        out = np.empty(obs.shape[:2], np.int64)
        for k in range(k_all):
            actor = actors[mirror_slot(k, k_all)] if mirrored else actors[k % len(actors)]
            cool = None if cooldown is None else cooldown[:, k]  # the UAV's own: read by feature functions
            out[:, k] = actor.greedy(obs[:, k], cool) if greedy else actor.sample(obs[:, k], tau, rng, cool)
        return out

    return act


def file_policy(
    path: str | Path, greedy: bool | None = None, mirrored: bool = False, params: ArenaParams | None = None
) -> TeamPolicy:
    """A frozen policy file as a TeamPolicy (see `actors_policy`). `greedy=None` flies it the way the file
    says (its "flight" metadata: greedy, or sampled at a temperature); True/False force the mode."""
    from uav_duel_agents.policy_file import load_policy

    pf = load_policy(path)
    mode, tau = flight_of(pf.metadata)
    g = mode == "greedy" if greedy is None else bool(greedy)
    try:
        return actors_policy(list(pf.actors.values()), g, mirrored, params, tau)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


def opponent_name(spec: str) -> str:
    """A short name for an opponent spec (a pilot's name; a file's stem after its prefix), for logs and pools."""
    for pre in (MIRRORED_PREFIX, POLICY_PREFIX):
        if spec.startswith(pre):
            return pre + Path(spec[len(pre) :]).stem
    return spec


def make_opponent(spec: str, params: ArenaParams | None = None) -> TeamPolicy:
    """Opponent from a spec string: pilot name, policy:FILE or policy-mirrored:FILE."""
    if spec.startswith(MIRRORED_PREFIX):
        return file_policy(spec[len(MIRRORED_PREFIX) :], mirrored=True, params=params)
    if spec.startswith(POLICY_PREFIX):
        return file_policy(spec[len(POLICY_PREFIX) :])
    return pilot_policy(spec, params)


class OpponentMix:
    """Arenas [start, stop) of a rollout each flown by one opponent; one call acts for all E arenas."""

    def __init__(self, parts: Sequence[tuple[str, TeamPolicy, int]]) -> None:
        self.names = [name for name, _, _ in parts]
        self.slices: list[slice] = []
        self.policies = [pol for _, pol, _ in parts]
        start = 0
        for _, _, count in parts:
            self.slices.append(slice(start, start + count))
            start += count
        self.n_envs = start

    def __call__(
        self, obs: np.ndarray, rng: np.random.Generator, cooldown: np.ndarray | None = None
    ) -> np.ndarray:
        if obs.shape[0] != self.n_envs:
            raise ValueError(f"opponent mix: {obs.shape[0]} arenas, built for {self.n_envs}")
        out = np.empty(obs.shape[:2], np.int64)
        for sl, pol in zip(self.slices, self.policies, strict=True):
            if sl.stop > sl.start:
                out[sl] = pol(obs[sl], rng, None if cooldown is None else cooldown[sl])
        return out

    def labels(self) -> np.ndarray:
        """(E,) index into `names` of each arena's opponent."""
        lab = np.empty(self.n_envs, np.int64)
        for i, sl in enumerate(self.slices):
            lab[sl] = i
        return lab


class Curriculum:
    """Where a run is in its schedule, and the opponent mix of the current phase for E arenas.

    The phase advances after a block (`observe_block`) when its `episodes` are done or its gate
    (`until_red_hits`) is met; the state (phase, the episode count it began at) is checkpointed."""

    def __init__(
        self,
        phases: Sequence[Phase],
        params: ArenaParams,
        pool: SelfPlayPool | None = None,
        pool_draws: int = 1,
    ) -> None:
        self.place = ScheduleState(phases)
        self.phases = self.place.phases
        self.params = params
        self.pool = pool
        self.pool_draws = pool_draws
        self._fixed: dict[str, TeamPolicy] = {}

    @property
    def phase(self) -> int:
        return self.place.phase

    @property
    def phase_start(self) -> int:
        """The episode count at which the current phase began."""
        return self.place.phase_start

    def observe_block(self, episodes: int, red_hits: float) -> bool:
        """After a block: `episodes` done in all, the block's mean red hits per episode. True if the phase
        advanced (at most one phase per block)."""
        why = self.place.observe_block(episodes, red_hits)
        if why:
            log.info("curriculum: phase %d (%s) from episode %d (%s)", self.phase, self.describe(), episodes,
                     f"gate: {red_hits:.2f} red hits per episode" if why == "gate" else "length")  # fmt: skip
        return bool(why)

    def mix(self, n_envs: int, rng: np.random.Generator) -> OpponentMix:
        """The current phase's opponents over n_envs arenas. A self-play share is split evenly among
        `pool_draws` pool members per block (PFSP draws, with replacement); with an empty pool it is flown by
        the scripted pilot."""
        parts: list[tuple[str, TeamPolicy, int]] = []
        for spec, sl in assignments(self.phases, 0, n_envs, phase=self.phase):
            count = sl.stop - sl.start
            if spec == SELF_PLAY:
                if self.pool is not None and len(self.pool):
                    k = max(1, min(self.pool_draws, count))
                    for share in split_counts(count, [1.0] * k):
                        name, pol = self.pool.draw(rng)
                        parts.append((f"{SELF_PLAY}:{name}", pol, share))
                    continue
                spec = "scripted"
            if spec not in self._fixed:
                self._fixed[spec] = make_opponent(spec, self.params)
            parts.append((spec, self._fixed[spec], count))
        return OpponentMix(parts)

    def describe(self) -> str:
        return "+".join(f"{s}:{w:g}" for s, w in self.phases[self.phase].opponents)

    def state(self) -> dict[str, int]:
        return self.place.state()

    def load_state(self, st: dict[str, Any]) -> None:
        self.place.load_state(st)


class SelfPlayPool:
    """Frozen snapshots of the learner's actors, flown blue in the mirror-image game, beside fixed members.

    PFSP (Vinyals et al. 2019): member j is drawn with weight (1 - w_j)^p + floor, w_j the learner's
    recent win rate against it (an exponential average; 0.5 before any game). Ratings: the Bradley-Terry
    fit of the league (`ratings.elo_ratings`) over the learner-vs-member records, the learner as one player.
    `fixed` members (name, TeamPolicy): opponents that PFSP draws like the snapshots but that never leave the
    pool (the core's pilots, frozen teams of other runs: TrainConfig.pool_fixed), the league of issue 24.
    """

    def __init__(
        self,
        params: ArenaParams,
        max_size: int = 8,
        power: float = 2.0,
        ema: float = 0.1,
        fixed: Sequence[tuple[str, TeamPolicy]] = (),
    ) -> None:
        self.params = params
        self.max_size, self.power, self.ema = max_size, power, ema
        # {"name", "tensors": [per-UAV contract tensors] (None: fixed), "actors" | "policy", "win", ...}
        self.members: list[dict[str, Any]] = [
            {
                "name": name,
                "tensors": None,
                "policy": pol,
                "win": 0.5,
                "games": 0,
                "score": 0.0,
                "fixed": True,
            }
            for name, pol in fixed
        ]

    def __len__(self) -> int:
        return len(self.members)

    def add(
        self, name: str, tensors: list[dict[str, np.ndarray]], features: FeatureSpec | None = None
    ) -> None:
        """Freeze a snapshot (per red UAV contract tensors, read through `features`: None = raw); the oldest
        goes beyond max_size."""
        from uav_duel_agents.policy_file import NumpyActor

        spec = features or FeatureSpec(RAW)
        actors = [NumpyActor({k: np.array(v, np.float32) for k, v in t.items()}, spec) for t in tensors]
        self.members.append({"name": name, "tensors": tensors, "actors": actors, "win": 0.5, "games": 0,
                             "score": 0.0, "features": spec, "fixed": False})  # fmt: skip
        snapshots = [j for j, m in enumerate(self.members) if not m["fixed"]]
        if len(snapshots) > self.max_size:
            self.members.pop(snapshots[0])

    def weights(self) -> np.ndarray:
        w = np.array([(1.0 - m["win"]) ** self.power for m in self.members]) + 0.05
        return w / w.sum()

    def draw(self, rng: np.random.Generator) -> tuple[str, TeamPolicy]:
        j = int(rng.choice(len(self.members), p=self.weights()))
        m = self.members[j]
        if m["fixed"]:
            return m["name"], m["policy"]
        return m["name"], actors_policy(m["actors"], greedy=False, mirrored=True, params=self.params)

    def record(self, name: str, red_won: np.ndarray) -> None:
        """Results of the learner (red) against member `name` (one bool per arena)."""
        for m in self.members:
            if m["name"] == name and len(red_won):
                rate = float(np.mean(red_won))
                m["win"] = (1 - self.ema) * m["win"] + self.ema * rate
                m["games"] += len(red_won)
                m["score"] += float(np.sum(red_won))

    def ratings(self) -> dict[str, float]:
        """Elo of every member with the learner pinned at 1000 (members it beats more rate lower)."""
        from .ratings import elo_ratings

        k = len(self.members) + 1
        score, games = np.zeros((k, k)), np.zeros((k, k))
        for j, m in enumerate(self.members, start=1):
            games[0, j] = games[j, 0] = m["games"]
            score[0, j] = m["score"]
            score[j, 0] = m["games"] - m["score"]
        if not games.any():
            return {}
        elo = elo_ratings(score, games, anchor=0, anchor_elo=1000.0)
        return {m["name"]: float(elo[j]) for j, m in enumerate(self.members, start=1)}

    # --- checkpoint state (tensors go to the checkpoint's safetensors, the rest to JSON) ----------------
    def state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        meta = [{k: m[k] for k in ("name", "win", "games", "score")}
                | ({"fixed": True} if m["fixed"] else {"n_actors": len(m["tensors"]), "features": m["features"].to_dict()})
                for m in self.members]  # fmt: skip
        arrays = {
            f"pool.{j}.{i}.{key}": np.asarray(v, np.float32)
            for j, m in enumerate(self.members)
            if not m["fixed"]
            for i, t in enumerate(m["tensors"])
            for key, v in t.items()
        }
        return {"members": meta}, arrays

    def load_state(self, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        members = meta.get("members")
        if not isinstance(members, list):
            raise ValueError("pool.members: must be a list")
        fixed = {m["name"]: m for m in self.members if m["fixed"]}
        saved_fixed = {m.get("name") for m in members if isinstance(m, dict) and m.get("fixed")}
        if saved_fixed != set(fixed):
            raise ValueError(
                f"pool: fixed members {sorted(map(str, saved_fixed))} were saved, this run has {sorted(fixed)}"
            )
        self.members = []
        for j, m in enumerate(members):
            if not isinstance(m, dict) or not isinstance(m.get("name"), str):
                raise ValueError(f"pool.members[{j}]: malformed")
            if m.get("fixed"):
                self.members.append(fixed[m["name"]])
                self._restore_stats(j, m)
                continue
            n = m.get("n_actors")
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise ValueError(f"pool.members[{j}].n_actors: {n!r}")
            tensors = []
            for i in range(n):
                pre = f"pool.{j}.{i}."
                tensors.append({k[len(pre) :]: v for k, v in arrays.items() if k.startswith(pre)})
            self.add(m["name"], tensors, FeatureSpec.from_dict(m.get("features") or {"name": RAW}))
            self._restore_stats(j, m)

    def _restore_stats(self, j: int, m: dict[str, Any]) -> None:
        last = self.members[-1]
        for key in ("win", "score"):
            v = m.get(key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"pool.members[{j}].{key}: {v!r}")
            last[key] = float(v)
        g = m.get("games")
        if isinstance(g, bool) or not isinstance(g, int) or g < 0:
            raise ValueError(f"pool.members[{j}].games: {g!r}")
        last["games"] = g
