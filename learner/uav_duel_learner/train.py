"""Headless trainer: a learner against the vectorised arena core, no ROS.

    python -m uav_duel_learner.train --algo cm-maddpg --episodes 1000 --seed 0 [--n-envs 16]
        [--opponent random|scripted|idle|policy:FILE|policy-mirrored:FILE] [--config FILE.yaml] [--out DIR] [--resume CKPT]
    python -m uav_duel_learner.train --config experiments/protocols/mappo_fight.yaml --seed 0 --out runs/mappo

Two runners over one `BatchArena` of E arenas in lockstep (all episodes have the fixed length t_max, so the
E episodes of a block start and end together), one per algorithm family, side by side over what they share
(`_Runner`: arena, opponents and curriculum, per-episode rows, CSV, TensorBoard, periodic evaluation,
checkpoints, the policy export):

- `Trainer`, the MADDPG family (off-policy): red acts through `MADDPG.act` at the schedule's tau_exp, every
  joint transition goes into the replay buffer, and updates follow the update ratio of the learner node (one
  rule, credit.py): once the buffer holds max(`warmup_steps`, `batch_size`) transitions, each new transition
  earns `updates_per_step` update credits and each update spends one. After a block: `end_episode(win)` per episode (W200 -> Eq. 25), then
  `maybe_meta_update` (Reptile).
- `PPOTrainer`, MAPPO (on-policy): rollouts of `rollout_steps` steps of the E arenas, each action with its
  behaviour log-probability; one `MAPPO.learn` per rollout.

Opponents: one fixed opponent (`opponent`), or a `curriculum` of phases (random, then scripted, then a mix
with past selves from the self-play pool, PFSP; `opponents.py`). Reproducibility: arena spawns are seeded
per block from (seed, block), the opponents and the replay sampling have their own generators, the
algorithm its torch generators; all are in the checkpoints, written at block boundaries, so a resumed run
(with the buffer saved, for the off-policy family) continues bit-for-bit.

Outputs in --out: episodes.csv (one row per episode, with the fire diagnostics), evals.csv (periodic
evaluations against scripted blue, greedy and sampled), tb/ (TensorBoard), checkpoints/ckpt-<episode>/,
policy.safetensors (the red actors in the agents' policy-file format, with provenance and flight mode).
"""

from __future__ import annotations

if __name__ == "__main__":  # one numpy BLAS thread, before numpy loads (as the nodes and the panel): the
    from uav_duel_sim.threads import pin_blas_threads  # evaluations' and the pool's numpy actors spin

    pin_blas_threads()  # OpenBLAS threads otherwise; torch's own threads stay `torch_threads`

import argparse
import contextlib
import csv
import logging
import shlex
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.params import N_ACTIONS, WIN_RED, ArenaParams, uav_names

from .buffer import NStepAccumulator, ReplayBuffer
from .checkpoint import CheckpointError, load_checkpoint, restore_rng, rng_state, save_checkpoint
from .config import ALL_ALGORITHMS, SELF_PLAY, TrainConfig
from .credit import UpdateCredit
from .evaluation import FireStats, choose_flight, evaluate
from .export import PolicyFile, export_policy, policy_metadata
from .heap import retain_freed_memory
from .maddpg import MADDPG
from .mappo import MAPPO, Rollout, global_state, win_sign
from .opponents import (
    Curriculum,
    OpponentMix,
    SelfPlayPool,
    TeamPolicy,
    actors_policy,
    make_opponent,
    opponent_name,
    pilot_policy,
)
from .shaping import posture_potential, shaping_reward
from .starts import hunting_starts

log = logging.getLogger(__name__)


@dataclass
class TrainResult:
    """Summary of a finished (or stopped) run."""

    episodes: int
    updates: int
    win_rate: float  # the last W200
    wall_s: float
    out_dir: Path | None
    policy_path: Path | None
    history: list[dict[str, Any]] = field(default_factory=list)


CSV_FIELDS_HEAD = ["episode", "win", "result", "red_return", "blue_return"]
CSV_FIELDS_TAIL = ["red_hits", "blue_hits", "red_misses", "tau_exp", "win_rate_200", "updates", "wall_time_s",
                   "red_shots", "red_fires", "fire_opportunities", "fire_taken", "opponent", "env_steps"]  # fmt: skip
EVAL_FIELDS = ["episode", "env_steps", "opponent", "mode", "win_rate", "red_hits", "blue_hits", "red_shots",
               "fire_opportunities", "p_fire_opportunity", "red_return", "blue_return"]  # fmt: skip
EVAL_SEED = 90_001  # evaluation spawns: the same games at every evaluation (common random numbers)


class _Runner:
    """What both families' trainers share; a subclass sets `self.algo` and implements `run_block`."""

    algo: Any

    def __init__(
        self,
        cfg: TrainConfig,
        out_dir: str | Path | None = None,
        command: str | None = None,
        check_held_out: bool = True,
    ) -> None:
        if check_held_out:  # the panel's held-out teams stay out of every training run (an exploiter may not)
            from .panel import refuse_held_out

            phases = cfg.curriculum or ()
            refuse_held_out([cfg.opponent, *cfg.pool_fixed, *(sp for ph in phases for sp, _ in ph.opponents)])
        self.cfg = cfg
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.command = command if command is not None else shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]])
        torch.set_num_threads(cfg.torch_threads)
        retain_freed_memory()  # warm pages for every update's tensors (heap.py)
        self.params = ArenaParams.from_dict(cfg.arena)
        p = self.params
        self.names = uav_names(p.n_red, p.n_blue)
        self.n_red = p.n_red
        self.arena = BatchArena(p, n_envs=cfg.n_envs, seed=cfg.seed)
        self.opponent_rng = np.random.default_rng([cfg.seed, 2])
        self.curriculum_rng = np.random.default_rng([cfg.seed, 4])
        self.pool: SelfPlayPool | None = None
        self.curriculum: Curriculum | None = None
        if cfg.curriculum is not None:
            if any(spec == SELF_PLAY for ph in cfg.curriculum for spec, _ in ph.opponents):
                self.pool = self._new_pool()
            self.curriculum = Curriculum(cfg.curriculum, p, self.pool, cfg.pool_draws)
            self.opponent: TeamPolicy | None = None
        else:
            self.opponent = make_opponent(cfg.opponent, p)
        self.fire = FireStats(cfg.n_envs)
        self.block = 0  # blocks of n_envs episodes done
        self.wall_s = 0.0  # wall time of finished blocks (kept across resumes)
        self.last_eval_episode = 0
        self.warm_start_info: dict[str, Any] | None = None  # the PPO trainer's warm start (checkpointed)
        self.history: list[dict[str, Any]] = []
        self._writer: Any = None
        self._csv_path = self.out_dir / "episodes.csv" if self.out_dir else None
        self._eval_path = self.out_dir / "evals.csv" if self.out_dir else None

    # -- opponents ------------------------------------------------------------------------------------
    def _new_pool(self) -> SelfPlayPool:
        fixed = [(opponent_name(s), make_opponent(s, self.params)) for s in self.cfg.pool_fixed]
        return SelfPlayPool(self.params, max_size=self.cfg.pool_size, fixed=fixed)

    def opponent_mix(self) -> OpponentMix:
        """Blue for the next block of episodes: the fixed opponent, or the curriculum's mix."""
        if self.curriculum is None:
            return OpponentMix([(self.cfg.opponent, self.opponent, self.cfg.n_envs)])
        return self.curriculum.mix(self.cfg.n_envs, self.curriculum_rng)

    def _maybe_snapshot(self) -> None:
        if self.pool is not None and self.block % self.cfg.pool_every == 0:
            tensors = [self.algo.export_actor_tensors(i) for i in range(self.n_red)]
            self.pool.add(f"ep{self.algo.episodes}", tensors, self.algo.features)

    # -- the team as the agents fly it ----------------------------------------------------------------
    def team_policy(self, greedy: bool, tau: float = 1.0) -> TeamPolicy:
        """The red actors exported and flown the way agents fly them (NumpyActor)."""
        from uav_duel_agents.policy_file import NumpyActor

        actors = [
            NumpyActor(self.algo.export_actor_tensors(i), self.algo.features) for i in range(self.n_red)
        ]
        return actors_policy(actors, greedy=greedy, tau=tau)

    def sample_tau(self) -> float:
        """The temperature of sampled flight (1: the policy itself; the MADDPG family: its tau_exp)."""
        return 1.0

    def evaluate_now(self, opponents: tuple[str, ...] = ("scripted",)) -> list[dict[str, Any]]:
        """Greedy and sampled play of the current team against each opponent (fixed evaluation spawns)."""
        rows = []
        for opp in opponents:
            blue = pilot_policy(opp, self.params)
            for mode, greedy in (("greedy", True), ("sample", False)):
                ev = evaluate(self.team_policy(greedy, self.sample_tau()), blue, self.cfg.eval_episodes,
                              EVAL_SEED, self.params, n_envs=min(200, self.cfg.eval_episodes))  # fmt: skip
                row = {
                    "episode": self.algo.episodes,
                    "env_steps": self.env_steps,
                    "opponent": opp,
                    "mode": mode,
                }
                row.update({k: ev[k] for k in EVAL_FIELDS if k in ev})
                rows.append(row)
        return rows

    def _periodic_eval(self) -> None:
        every = self.cfg.eval_every
        if not every or self.algo.episodes - self.last_eval_episode < every:
            return
        self.last_eval_episode = self.algo.episodes
        rows = self.evaluate_now()
        if self._eval_path is not None:
            new = not self._eval_path.exists()
            with self._eval_path.open("a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=EVAL_FIELDS)
                if new:
                    w.writeheader()
                w.writerows(rows)
        if self._writer is not None:
            for r in rows:
                for k in ("win_rate", "red_hits", "blue_hits", "p_fire_opportunity"):
                    self._writer.add_scalar(f"eval_{r['opponent']}_{r['mode']}/{k}", r[k], r["episode"])
        for r in rows:
            log.info("eval at episode %d vs %s (%s): win %.3f, hits %.2f - %.2f", r["episode"], r["opponent"],
                     r["mode"], r["win_rate"], r["red_hits"], r["blue_hits"])  # fmt: skip

    @property
    def env_steps(self) -> int:
        return int(self.algo.episodes * self.params.t_max)

    # -- one block's rows -----------------------------------------------------------------------------
    def _episode_rows(self, mix: OpponentMix, tau: float) -> list[dict[str, Any]]:
        """CSV rows of the E episodes just finished; feeds wins to the algorithm's window (and the pool)."""
        r = self.n_red
        st = self.arena.state
        winners = self.arena.winner()
        team = self.arena.team_returns()
        labels = mix.labels()
        rows = []
        for k in range(self.cfg.n_envs):
            won = bool(winners[k] == WIN_RED)
            sched = self.algo.end_episode(won)
            row: dict[str, Any] = {
                "episode": self.algo.episodes,
                "win": int(won),
                "result": ("red", "blue", "draw")[int(winners[k])],
                "red_return": float(team[k, 0]),
                "blue_return": float(team[k, 1]),
            }
            for j, name in enumerate(self.names):
                row[f"return_{name}"] = float(st.returns[k, j])
            row.update(
                red_hits=int(st.hits[k, :r].sum()),
                blue_hits=int(st.hits[k, r:].sum()),
                red_misses=int(st.misses[k, :r].sum()),
                tau_exp=float(sched.get("tau_exp", tau)),
                win_rate_200=float(sched["win_rate"]),
                updates=self.algo.updates,
                wall_time_s=round(self.wall_s, 3),
                red_shots=int(st.shots[k, :r].sum()),
                red_fires=int(self.fire.fires[k]),
                fire_opportunities=int(self.fire.opportunities[k]),
                fire_taken=int(self.fire.taken[k]),
                opponent=mix.names[labels[k]],
                env_steps=self.env_steps,
            )
            rows.append(row)
        if self.curriculum is not None:
            self.curriculum.observe_block(self.algo.episodes, float(st.hits[:, :r].sum(1).mean()))
        if self.pool is not None:
            won = winners == WIN_RED
            for i, name in enumerate(mix.names):
                if name.startswith(SELF_PLAY + ":"):
                    self.pool.record(name.split(":", 1)[1], won[labels == i])
        return rows

    # -- logging --------------------------------------------------------------------------------------
    def _csv_fields(self) -> list[str]:
        return [*CSV_FIELDS_HEAD, *(f"return_{n}" for n in self.names), *CSV_FIELDS_TAIL]

    def _log_block(self, rows: list[dict[str, Any]], acc: dict[str, float], n_up: int, dt: float) -> None:
        self.history.extend(rows)
        if self._csv_path is not None:
            new = not self._csv_path.exists()
            with self._csv_path.open("a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=self._csv_fields())
                if new:
                    w.writeheader()
                w.writerows(rows)
        if self._writer is not None:
            ep = self.algo.episodes
            last = rows[-1]
            wr = self._writer.add_scalar
            wr("episode/win_rate_200", last["win_rate_200"], ep)
            wr("episode/tau_exp", last["tau_exp"], ep)
            for key in ("red_return", "blue_return", "red_hits", "blue_hits", "red_shots", "red_fires",
                        "fire_opportunities"):  # fmt: skip
                wr(f"episode/{key}", np.mean([x[key] for x in rows]), ep)
            opp = sum(x["fire_opportunities"] for x in rows)
            if opp:
                wr("episode/p_fire_opportunity", sum(x["fire_taken"] for x in rows) / opp, ep)
            wr("speed/updates_per_s", n_up / dt if dt > 0 else 0.0, ep)
            wr("speed/env_steps_per_s", len(rows) * self.params.t_max / dt if dt > 0 else 0.0, ep)
            for k, v in acc.items():
                wr(f"update/{k}", v / max(n_up, 1), ep)
            if self.pool is not None:
                for name, elo in self.pool.ratings().items():
                    wr(f"pool/elo_{name}", elo, ep)

    # -- checkpoints ----------------------------------------------------------------------------------
    def _runner_state(self) -> dict[str, Any]:
        st: dict[str, Any] = {
            "block": self.block,
            "wall_s": self.wall_s,
            "last_eval_episode": self.last_eval_episode,
            "opponent_rng": rng_state(self.opponent_rng),
            "curriculum_rng": rng_state(self.curriculum_rng),
            "warm_start": self.warm_start_info,
        }
        if self.pool is not None:
            st["pool"], _ = self.pool.state()
        if self.curriculum is not None:
            st["curriculum"] = self.curriculum.state()
        return st

    def _pool_tensors(self) -> dict[str, torch.Tensor]:
        if self.pool is None:
            return {}
        _, arrays = self.pool.state()
        return {k: torch.from_numpy(v) for k, v in arrays.items()}

    def _restore_runner(self, tr: dict[str, Any], tensors: dict[str, torch.Tensor]) -> None:
        block = tr["block"]
        if not (isinstance(block, int) and block >= 0):
            raise ValueError("trainer.block must be a non-negative integer")
        opponent_rng = restore_rng(tr["opponent_rng"], "trainer.opponent_rng")
        curriculum_rng = restore_rng(
            tr.get("curriculum_rng", rng_state(self.curriculum_rng)), "trainer.curriculum_rng"
        )
        if self.pool is not None:
            pool = self._new_pool()
            arrays = {k: v.numpy() for k, v in tensors.items() if k.startswith("pool.")}
            pool.load_state(tr.get("pool") or {"members": []}, arrays)
            self.pool.members = pool.members
        if self.curriculum is not None:
            self.curriculum.load_state(tr.get("curriculum") or {"phase": 0, "phase_start": 0})
        self.block = block
        self.wall_s = float(tr.get("wall_s", 0.0))
        self.last_eval_episode = int(tr.get("last_eval_episode", 0))
        ws = tr.get("warm_start")
        self.warm_start_info = ws if isinstance(ws, dict) else None
        self.opponent_rng, self.curriculum_rng = opponent_rng, curriculum_rng

    def _check_config(self, path: str | Path, saved: dict[str, Any]) -> None:
        mine = self.cfg.to_dict()
        saved = dict(saved)
        if isinstance(saved.get("learner"), dict):  # fields added since the checkpoint take their defaults
            with contextlib.suppress(ValueError):  # else compared as written: it differs
                saved["learner"] = type(self.cfg.learner).from_dict(saved["learner"]).to_dict()
        for key in ("algo", "seed", "n_envs", "opponent", "curriculum", "rollout_steps", "learner", "arena",
                    "pool_fixed", "pool_draws", "pool_every", "pool_size", "hunt_starts", "shaping_weight",
                    "shaping_anneal_episodes", "warm_start_pilot", "init_policy"):  # fmt: skip
            if saved.get(key, mine.get(key)) != mine.get(key):
                raise CheckpointError(
                    f"{path}: {key} differs: checkpoint {saved.get(key)!r}, run {mine.get(key)!r}"
                )

    # -- export -----------------------------------------------------------------------------------------
    def choose_flight(self) -> tuple[dict[str, Any], dict[str, Any] | None]:
        """The flight mode of the exported file, and the evaluation that chose it (auto)."""
        tau = self.sample_tau()
        if self.cfg.flight == "greedy":
            return {"mode": "greedy"}, None
        if self.cfg.flight == "sample":
            return {"mode": "sample", "tau": tau}, None
        scripted = pilot_policy("scripted", self.params)
        n = self.cfg.eval_episodes
        return choose_flight(self.team_policy, scripted, n, EVAL_SEED, self.params, tau)

    def policy_file(self) -> PolicyFile:
        """The red actors with provenance, the arena's parameters and the flight mode (`export_policy`)."""
        actors = {self.names[i]: self.algo.export_actor_tensors(i) for i in range(self.n_red)}
        flight, chosen_by = self.choose_flight()
        prov: dict[str, Any] = {
            "command": self.command,
            "seed": self.cfg.seed,
            "episodes": self.algo.episodes,
            "updates": self.algo.updates,
            "env_steps": self.env_steps,
            "opponent": self.cfg.opponent if self.cfg.curriculum is None else "curriculum",
            # None before the first episode ends (the window is empty; JSON has no NaN)
            "final_win_rate_200": self.algo.win_rate if self.algo.episodes else None,
        }
        if chosen_by is not None:
            prov["flight_chosen_by"] = {
                "opponent": "scripted",
                "episodes": self.cfg.eval_episodes,
                **chosen_by,
            }
        if self.cfg.curriculum is not None:
            prov["curriculum"] = self.cfg.to_dict()["curriculum"]
        info = self.warm_start_info
        if info:
            last = info["rounds"][-1]
            prov["warm_start"] = {"pilot": info["pilot"], "arena_steps": info["arena_steps"],
                                  "rounds": len(info["rounds"]), "agreement": last["bc_agreement"]}  # fmt: skip
        if self.cfg.init_policy:
            prov["init_policy"] = self.cfg.init_policy
        meta = policy_metadata(self.cfg.algo, self.algo.updates, prov, self.cfg.learner.to_dict(),
                               self.params.to_dict(), flight)  # fmt: skip
        return PolicyFile(actors, meta, self.algo.features)

    # -- the whole run ----------------------------------------------------------------------------------
    def run_block(self) -> list[dict[str, Any]]:
        raise NotImplementedError

    def checkpoint(self, path: str | Path, include_buffer: bool | None = None) -> Path:
        """Everything needed to continue this run exactly (the off-policy buffer only if asked/configured)."""
        self._check_boundary()
        inc = self.cfg.keep_buffer_in_checkpoint if include_buffer is None else include_buffer
        buf_meta, buf = self._family_buffer(inc)
        state = {
            "kind": "headless-trainer",
            "train_config": self.cfg.to_dict(),
            "algo": self.algo.state_json(),
            "trainer": {**self._runner_state(), **self._family_state()},
            "buffer": buf_meta,
        }
        return save_checkpoint(path, {**self.algo.state_tensors(), **self._pool_tensors()}, state, buf)

    def restore(self, path: str | Path) -> None:
        """Continue from a checkpoint written by `checkpoint` (same config required); a CheckpointError
        naming the problem leaves the trainer as it was."""
        ck = load_checkpoint(path)
        st = ck.state
        if st.get("kind") != "headless-trainer":
            raise CheckpointError(f"{path}: not a headless-trainer checkpoint (kind={st.get('kind')!r})")
        self._check_config(path, st.get("train_config", {}))
        try:
            tr = st["trainer"]
            commit = self._restore_family(tr, st, ck.buffer)
            algo_tensors = {k: v for k, v in ck.tensors.items() if not k.startswith("pool.")}
            self.algo.load_state(algo_tensors, st["algo"])
            self._restore_runner(tr, ck.tensors)
        except (KeyError, TypeError, ValueError) as e:
            raise CheckpointError(f"{path}: inconsistent checkpoint: {e}") from None
        commit()
        log.info("resumed from %s at episode %d, %d updates", path, self.algo.episodes, self.algo.updates)

    # family hooks of the checkpoint (the on-policy family keeps no buffer and no credit)
    def _check_boundary(self) -> None:
        """Checkpoints are written between episodes only."""

    def _family_state(self) -> dict[str, Any]:
        return {}

    def _family_buffer(self, include: bool) -> tuple[dict[str, Any] | None, dict[str, np.ndarray] | None]:
        return None, None

    def _restore_family(
        self, tr: dict[str, Any], st: dict[str, Any], buffer: dict[str, np.ndarray] | None
    ) -> Any:
        """Validate the family's part of a checkpoint; returns a function that applies it."""
        raise NotImplementedError

    def run(self, episodes: int | None = None, progress: bool = True) -> TrainResult:
        """Train until `episodes` (default cfg.episodes) episodes are done, rounded up to whole blocks."""
        cfg = self.cfg
        target = cfg.episodes if episodes is None else episodes
        if target % cfg.n_envs:
            log.warning("episodes=%d is not a multiple of n_envs=%d: rounding up", target, cfg.n_envs)
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            if cfg.tensorboard and self._writer is None:
                from torch.utils.tensorboard import SummaryWriter

                self._writer = SummaryWriter(str(self.out_dir / "tb"))
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=target, initial=min(self.algo.episodes, target), unit="ep", dynamic_ncols=True)
        last_ckpt = self.algo.episodes
        self._before_training()
        try:
            while self.algo.episodes < target:
                u0, t0 = self.algo.updates, time.perf_counter()
                rows = self.run_block()
                ups = (self.algo.updates - u0) / max(time.perf_counter() - t0, 1e-9)
                if bar is not None:
                    bar.update(len(rows))
                    if rows:
                        bar.set_postfix(w200=f"{rows[-1]['win_rate_200']:.3f}", hits=f"{np.mean([x['red_hits'] for x in rows]):.2f}",
                                        ups=f"{ups:.0f}", upd=self.algo.updates)  # fmt: skip
                every = cfg.checkpoint_every
                if (
                    self.out_dir is not None
                    and every
                    and self.algo.episodes - last_ckpt >= every
                    and self.at_boundary
                ):
                    self.checkpoint(self.out_dir / "checkpoints" / f"ckpt-{self.algo.episodes:07d}")
                    last_ckpt = self.algo.episodes
        finally:
            if bar is not None:
                bar.close()
        policy_path = None
        if self.out_dir is not None:
            self.checkpoint(self.out_dir / "checkpoints" / f"ckpt-{self.algo.episodes:07d}")
            policy_path = export_policy(self.out_dir / "policy.safetensors", self.policy_file())
            if self._writer is not None:
                self._writer.flush()
        return TrainResult(
            episodes=self.algo.episodes,
            updates=self.algo.updates,
            win_rate=self.algo.win_rate,
            wall_s=self.wall_s,
            out_dir=self.out_dir,
            policy_path=policy_path,
            history=self.history,
        )

    @property
    def at_boundary(self) -> bool:
        """Whether the arenas are between episodes (checkpoints are only written there)."""
        return True

    def _before_training(self) -> None:
        """Hook before the first block of `run` (the PPO trainer's warm start)."""

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


class Trainer(_Runner):
    """The MADDPG family: replay buffer, update ratio, Reptile; see the module docstring."""

    def __init__(
        self, cfg: TrainConfig, out_dir: str | Path | None = None, command: str | None = None
    ) -> None:
        if cfg.on_policy:
            raise ValueError(f"Trainer runs the MADDPG family; {cfg.algo} is on-policy (PPOTrainer)")
        super().__init__(cfg, out_dir, command)
        p, lc = self.params, cfg.learner
        self.algo = MADDPG(lc, p.n_red, p.n_blue, p.obs_dim, N_ACTIONS, seed=cfg.seed)
        self.buffer = ReplayBuffer(lc.buffer_size, p.n_agents, p.obs_dim)
        self.sample_rng = np.random.default_rng([cfg.seed, 1])
        self.credit = UpdateCredit.of(lc)  # the update ratio (credit.py; the learner node's rule too)
        self.collected = 0  # transitions collected
        # n-step rows (beyond the paper): a block always ends with its episodes, so nothing is held
        # across blocks (or checkpoints)
        self.nstep = NStepAccumulator(lc.n_step, lc.gamma) if lc.n_step > 1 else None

    def sample_tau(self) -> float:
        return float(self.algo.tau_exp)

    # -- sampling helpers shared with meta ------------------------------------------------------------
    def _sample(self, recent: int | None = None) -> dict[str, torch.Tensor]:
        return self.buffer.sample(self.cfg.learner.batch_size, self.sample_rng, recent=recent)

    def _sample_recent(self) -> dict[str, torch.Tensor]:
        return self._sample(recent=self.cfg.learner.meta_recent_episodes * self.params.t_max)

    # -- one block of n_envs episodes -----------------------------------------------------------------
    def run_block(self) -> list[dict[str, Any]]:
        """Play n_envs episodes in lockstep, learning as the update ratio allows; returns their CSV rows."""
        cfg, p = self.cfg, self.params
        t0 = time.perf_counter()
        seed = int(np.random.SeedSequence([cfg.seed, 3, self.block]).generate_state(1)[0])
        obs = self.arena.reset(seed=seed)
        mix = self.opponent_mix()
        self.fire.reset()
        r, e = self.n_red, cfg.n_envs
        metrics_acc: dict[str, float] = {}
        n_up = 0
        versions = np.zeros((e, p.n_agents), np.uint32)
        for _ in range(p.t_max):
            tau = self.algo.tau_exp
            cool = self.arena.cooldown
            a_red = self.algo.act(obs[:, :r], tau)
            a_blue = mix(obs[:, r:], self.opponent_rng, cool[:, r:])
            self.fire.add(obs[:, :r], cool[:, :r], a_red, p)
            actions = np.concatenate([a_red, a_blue], axis=1)
            res = self.arena.step(actions)
            versions[:, :r] = min(self.algo.updates + 1, 2**32 - 1)
            if self.nstep is None:
                self.buffer.add(obs, actions, res.rewards, res.obs, res.terminated, res.truncated, versions)
            else:
                for tr in self.nstep.push(obs, actions, res.rewards, res.obs, res.terminated, res.truncated,
                                          versions.copy()):  # fmt: skip
                    self.buffer.add(**tr)
            self.collected += e
            self.credit.earn(e, len(self.buffer))
            while self.credit.ready(len(self.buffer)):
                m = self.algo.update(self._sample())
                self.credit.spend()
                n_up += 1
                for k, v in m.items():
                    metrics_acc[k] = metrics_acc.get(k, 0.0) + v
            obs = res.obs
        dt = time.perf_counter() - t0
        self.wall_s += dt
        rows = self._episode_rows(mix, self.algo.tau_exp)
        self.algo.maybe_meta_update(self._sample_recent)
        self.block += 1
        self._maybe_snapshot()
        self._log_block(rows, metrics_acc, n_up, dt)
        self._periodic_eval()
        return rows

    # -- checkpoint hooks -------------------------------------------------------------------------------
    def _family_state(self) -> dict[str, Any]:
        return {
            "credit": self.credit.value,
            "collected": self.collected,
            "sample_rng": rng_state(self.sample_rng),
        }

    def _family_buffer(self, include: bool) -> tuple[dict[str, Any] | None, dict[str, np.ndarray] | None]:
        return (self.buffer.state_meta(), self.buffer.state_arrays()) if include else (None, None)

    def _restore_family(
        self, tr: dict[str, Any], st: dict[str, Any], buffer: dict[str, np.ndarray] | None
    ) -> Any:
        credit, collected = UpdateCredit.checked(tr["credit"], "trainer.credit"), tr["collected"]
        if not (isinstance(collected, int) and collected >= 0):
            raise ValueError("trainer.collected must be a non-negative integer")
        sample_rng = restore_rng(tr["sample_rng"], "trainer.sample_rng")
        if buffer is not None:
            if not isinstance(st.get("buffer"), dict):
                raise ValueError("buffer metadata missing")
            self.buffer.load_state(st["buffer"], buffer)

        def commit() -> None:
            self.credit.value, self.collected, self.sample_rng = credit, collected, sample_rng
            if buffer is None:
                log.warning(
                    "the checkpoint has no replay buffer: training resumes with an empty buffer (new warm-up)"
                )

        return commit


class PPOTrainer(_Runner):
    """MAPPO: rollouts of the E arenas, one PPO update per rollout; see the module docstring."""

    def __init__(
        self,
        cfg: TrainConfig,
        out_dir: str | Path | None = None,
        command: str | None = None,
        check_held_out: bool = True,
    ) -> None:
        if not cfg.on_policy:
            raise ValueError(f"PPOTrainer runs on-policy learners; {cfg.algo} is the MADDPG family (Trainer)")
        super().__init__(cfg, out_dir, command, check_held_out)
        p = self.params
        t, tmax = cfg.rollout_steps, p.t_max
        if tmax % t and t % tmax:
            raise ValueError(f"rollout_steps: {t} must divide t_max={tmax} or be a multiple of it")
        self.algo = MAPPO(
            cfg.learner,
            p.n_red,
            p.n_blue,
            p.obs_dim,
            N_ACTIONS,
            seed=cfg.seed,
            t_cool=p.t_cool,
            device=cfg.device,
        )
        self.t_now = 0  # step of the running episodes (0: between episodes)
        self._obs: np.ndarray | None = None
        self._mix: OpponentMix | None = None
        self.shaping_sum = 0.0  # the shaping added to red's training rewards so far (logged per update)
        if cfg.init_policy:
            init_actor_from_policy(self.algo, cfg.init_policy, self.names[: self.n_red])

    def warm_start(self) -> dict[str, Any]:
        """DAgger from `warm_start_pilot` (TrainConfig): clone the pilot, then label the actor's own states."""
        cfg, p, r = self.cfg, self.params, self.n_red
        teacher = pilot_policy(cfg.warm_start_pilot, p)
        rng = np.random.default_rng([cfg.seed, 9])
        blocks = max(1, -(-cfg.warm_start_episodes // cfg.n_envs))
        inputs: list[np.ndarray] = []
        labels: list[np.ndarray] = []
        rounds: list[dict[str, float]] = []
        steps = 0
        for rnd in range(cfg.warm_start_rounds):
            wins = 0
            for b in range(blocks):
                seed = int(np.random.SeedSequence([cfg.seed, 8, rnd, b]).generate_state(1)[0])
                obs, mix = self.arena.reset(seed=seed), self.opponent_mix()
                for _ in range(p.t_max):
                    cool = self.arena.cooldown
                    label = teacher(obs[:, :r], rng, cool[:, :r])
                    inputs.append(self.algo.actor_inputs(obs[:, :r], cool[:, :r] / max(p.t_cool, 1)))
                    labels.append(label)
                    a_red = label if rnd == 0 else self.algo.act(obs[:, :r], cooldown=cool[:, :r])[0]
                    act = np.concatenate([a_red, mix(obs[:, r:], self.opponent_rng, cool[:, r:])], axis=1)
                    obs = self.arena.step(act).obs
                steps += cfg.n_envs * p.t_max
                wins += int((self.arena.winner() == WIN_RED).sum())
            x = np.concatenate(inputs)
            m = self.algo.imitate(
                x, np.concatenate(labels), cfg.warm_start_epochs, cfg.learner.minibatch_size
            )
            m.update(round=rnd, samples=len(x), flown_by="pilot" if rnd == 0 else "actor",
                     win_rate=wins / (blocks * cfg.n_envs))  # fmt: skip
            rounds.append(m)
            log.info("warm start round %d (%s flew, win %.2f): %d samples, loss %.3f, agreement %.3f", rnd,
                     m["flown_by"], m["win_rate"], len(x), m["bc_loss"], m["bc_agreement"])  # fmt: skip
        self.warm_start_info = {"pilot": cfg.warm_start_pilot, "arena_steps": steps, "rounds": rounds}
        return self.warm_start_info

    @property
    def at_boundary(self) -> bool:
        return self.t_now == 0

    @property
    def shaping_weight(self) -> float:
        """The shaping's weight now: shaping_weight, annealed linearly to 0 over shaping_anneal_episodes."""
        w, span = self.cfg.shaping_weight, self.cfg.shaping_anneal_episodes
        return w if not span else w * max(0.0, 1.0 - self.algo.episodes / span)

    def _before_training(self) -> None:
        if self.cfg.warm_start_pilot and self.algo.updates == 0 and self.warm_start_info is None:
            self.warm_start()

    def _start_block(self) -> None:
        seed = int(np.random.SeedSequence([self.cfg.seed, 3, self.block]).generate_state(1)[0])
        self._obs = self.arena.reset(seed=seed)
        if self.cfg.hunt_starts > 0:  # a share of the arenas from a hunting start (starts.py)
            rng = np.random.default_rng([self.cfg.seed, 5, self.block])
            pick = rng.random(self.cfg.n_envs) < self.cfg.hunt_starts
            if pick.any():
                st = self.arena.state
                pos, yaw, _ = hunting_starts(rng, int(pick.sum()), self.params)
                st.pos[pick], st.yaw[pick] = pos, yaw
                self._obs = self.arena.set_state(pos=st.pos, yaw=st.yaw)
        self._mix = self.opponent_mix()
        self.fire.reset()

    def collect(self) -> tuple[Rollout, list[dict[str, Any]]]:
        """One rollout of `rollout_steps` steps; the CSV rows of the episodes that ended in it."""
        cfg, p = self.cfg, self.params
        r, e, t_len = self.n_red, cfg.n_envs, cfg.rollout_steps
        o_dim, s_dim = p.obs_dim, self.algo.state_dim
        obs_b = np.empty((t_len, e, r, o_dim), np.float32)
        state_b = np.empty((t_len, e, s_dim), np.float32)
        act_b = np.empty((t_len, e, r), np.int64)
        logp_b = np.empty((t_len, e, r), np.float32)
        rew_b = np.empty((t_len, e, r), np.float32)
        done_b = np.zeros((t_len, e), bool)
        rows: list[dict[str, Any]] = []
        shape_w = self.shaping_weight
        t0 = time.perf_counter()
        for k in range(t_len):
            if self.t_now == 0:
                self._start_block()
            obs, mix = self._obs, self._mix
            cool = self.arena.cooldown
            a_red, logp = self.algo.act(obs[:, :r], cooldown=cool[:, :r])
            phi = posture_potential(obs, r) if shape_w else None
            a_blue = mix(obs[:, r:], self.opponent_rng, cool[:, r:])
            self.fire.add(obs[:, :r], cool[:, :r], a_red, p)
            obs_b[k] = obs[:, :r]
            state_b[k] = global_state(obs, cool, self.t_now, p.t_max, p.t_cool)
            act_b[k], logp_b[k] = a_red, logp
            res = self.arena.step(np.concatenate([a_red, a_blue], axis=1))
            rew_b[k] = res.rewards[:, :r]
            self.t_now += 1
            self._obs = res.obs
            ended = self.t_now == p.t_max or bool(res.terminated.any())
            if phi is not None:  # training reward only: the arena's returns and winner stay Table 1
                f = shape_w * shaping_reward(
                    phi, posture_potential(res.obs, r), np.full(e, ended), cfg.learner.gamma
                )
                rew_b[k] += f
                self.shaping_sum += float(f.sum())
            if ended:
                done_b[k] = True
                if cfg.learner.win_bonus:
                    rew_b[k] += cfg.learner.win_bonus * win_sign(self.arena.winner())[:, None]
                self.wall_s += time.perf_counter() - t0
                t0 = time.perf_counter()
                rows += self._episode_rows(mix, 1.0)
                self.block += 1
                self._maybe_snapshot()  # the policy that played these episodes
                self.t_now = 0
        self.wall_s += time.perf_counter() - t0
        # After the last step: the running episodes' next state (any value after an end is masked by done).
        last = global_state(self._obs, self.arena.cooldown, self.t_now, p.t_max, p.t_cool)
        return Rollout(obs_b, state_b, act_b, logp_b, rew_b, done_b, last), rows

    def run_block(self) -> list[dict[str, Any]]:
        """One rollout and one PPO update; returns the rows of the episodes that ended."""
        t0 = time.perf_counter()
        ro, rows = self.collect()
        t1 = time.perf_counter()
        m = self.algo.learn(ro)
        if self.cfg.shaping_weight:
            m.update(shaping_weight=self.shaping_weight, shaping_per_step=self.shaping_sum / ro.steps)
            self.shaping_sum = 0.0
        dt_learn = time.perf_counter() - t1
        self.wall_s += dt_learn
        m.update(rollout_s=t1 - t0, learn_s=dt_learn)
        if rows:
            self._log_block(rows, m, 1, time.perf_counter() - t0)
            self._periodic_eval()
        return rows

    def _check_boundary(self) -> None:
        if self.t_now != 0:
            raise RuntimeError("PPOTrainer.checkpoint: only between episodes (the arena state is not saved)")

    def _restore_family(
        self, tr: dict[str, Any], st: dict[str, Any], buffer: dict[str, np.ndarray] | None
    ) -> Any:
        def commit() -> None:
            self.t_now = 0

        return commit


def init_actor_from_policy(algo: MAPPO, path: str | Path, red_names: list[str]) -> None:
    """Start a MAPPO actor from a policy file's red actors (TrainConfig.init_policy); ValueError naming the file."""
    from uav_duel_agents.policy_file import load_policy

    pf = load_policy(path)
    names = [n for n in red_names if n in pf.actors] or list(pf.actors)[: len(red_names)]
    actors = [pf.actors[n] for n in names]
    try:
        algo.init_actor([a.tensors() for a in actors], actors[0].features)
    except (KeyError, ValueError) as e:
        raise ValueError(f"init_policy {path}: {e}") from None


def make_trainer(cfg: TrainConfig, out_dir: str | Path | None = None, command: str | None = None) -> _Runner:
    """The runner of the config's algorithm family."""
    return (PPOTrainer if cfg.on_policy else Trainer)(cfg, out_dir, command=command)


def train(
    cfg: TrainConfig,
    out_dir: str | Path | None = None,
    resume: str | Path | None = None,
    progress: bool = True,
    command: str | None = None,
) -> TrainResult:
    """Run a whole headless training (the function experiments and the demo call)."""
    trainer = make_trainer(cfg, out_dir, command=command)
    try:
        if resume is not None:
            trainer.restore(resume)
        return trainer.run(progress=progress)
    finally:
        trainer.close()


def build_config(args: argparse.Namespace) -> TrainConfig:
    """TrainConfig from --config (YAML) with the CLI flags given on top."""
    overrides: dict[str, Any] = {}
    for key in ("algo", "episodes", "seed", "n_envs", "opponent"):
        val = getattr(args, key)
        if val is not None:
            overrides[key] = val
    if args.config:
        return TrainConfig.from_yaml(args.config, overrides)
    return TrainConfig.from_dict(overrides)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m uav_duel_learner.train", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("--algo", choices=sorted(ALL_ALGORITHMS), default=None, help="default: cm-maddpg")
    ap.add_argument("--episodes", type=int, default=None, help="default: 1000")
    ap.add_argument("--seed", type=int, default=None, help="default: 0")
    ap.add_argument("--n-envs", dest="n_envs", type=int, default=None, help="parallel arenas (default 16)")
    ap.add_argument(
        "--opponent",
        default=None,
        help="random | scripted | idle | policy:FILE | policy-mirrored:FILE (default random)",
    )
    ap.add_argument("--config", default=None, help="YAML: trainer fields, learner: {...}, arena: {...}")
    ap.add_argument("--out", default="runs/train", help="output directory (default runs/train)")
    ap.add_argument("--resume", default=None, help="checkpoint directory to continue from")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        cfg = build_config(args)
    except (ValueError, OSError) as e:
        log.error("bad configuration: %s", e)
        return 2
    opp = cfg.opponent if cfg.curriculum is None else "curriculum"
    log.info("training %s for %d episodes, seed %d, %d envs, opponent %s -> %s",
             cfg.algo, cfg.episodes, cfg.seed, cfg.n_envs, opp, args.out)  # fmt: skip
    try:
        res = train(cfg, args.out, resume=args.resume, progress=not args.no_progress)
    except CheckpointError as e:
        log.error("cannot resume: %s", e)
        return 2
    except ValueError as e:  # e.g. an unreadable or malformed opponent policy file, bad arena params
        log.error("cannot train: %s", e)
        return 2
    log.info("done: %d episodes, %d updates, W200 %.3f, %.0f s; policy %s",
             res.episodes, res.updates, res.win_rate, res.wall_s, res.policy_path)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
