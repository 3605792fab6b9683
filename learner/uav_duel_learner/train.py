"""Headless trainer: the learner's algorithm against the vectorised arena core, no ROS.

    python -m uav_duel_learner.train --algo cm-maddpg --episodes 1000 --seed 0 [--n-envs 16]
        [--opponent random|scripted|idle|policy:FILE|policy-mirrored:FILE] [--config FILE.yaml] [--out DIR] [--resume CKPT]

`Trainer` (and the one-call `train()`) is the reusable loop that experiments and the demo call; the CLI is a
thin wrapper. The loop steps E arenas in lockstep with one `BatchArena` (all episodes have the fixed length
t_max, so the E episodes of a "block" start and end together): red acts through `MADDPG.act` at the
schedule's tau_exp, blue through the opponent; every joint transition goes into the replay buffer, and
updates follow the update ratio exactly as in the learner node: once the buffer holds `warmup_steps`
transitions, each new transition earns `updates_per_step` update credits and each update spends one.
After a block: `end_episode(win)` per episode (W200 -> Eq. 25), then `maybe_meta_update` (Reptile).

Reproducibility: arena spawns are seeded per block from (seed, block), the opponent and the replay sampling
have their own generators, the algorithm its torch generators; all are in the checkpoints, which are
written at block boundaries, so a resumed run (with the buffer saved) continues bit-for-bit.

Outputs in --out: episodes.csv (one row per episode), tb/ (TensorBoard), checkpoints/ckpt-<episode>/,
policy.safetensors (the red actors in the agents' policy-file format, with provenance).
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import logging
import math
import shlex
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.observation import mirror_observations
from uav_duel_sim.core.params import N_ACTIONS, WIN_RED, Action, ArenaParams, uav_names

from .buffer import ReplayBuffer
from .checkpoint import CheckpointError, load_checkpoint, restore_rng, rng_state, save_checkpoint
from .config import ALGORITHMS, MIRRORED_PREFIX, POLICY_PREFIX, TrainConfig
from .maddpg import MADDPG

log = logging.getLogger(__name__)

OBS_LAYOUT = (
    "[x_self, y_self, (x, y) of each teammate in arena order, (x, y) of each opponent in arena order, "
    "v_self, yaw_self] (uav_duel_sim.core.observation, docs/arena-spec.md)"
)
ACTION_MAP = {int(a): a.name.lower() for a in Action}

#: A team policy: (obs (E, K, O), rng, cooldown (E, K) or None) -> actions (E, K). The cooldown is the UAVs'
#: own weapon state (the core's pilots use it: the random pilot never fires while cooling down).
TeamPolicy = Callable[[np.ndarray, np.random.Generator, "np.ndarray | None"], np.ndarray]


# --- opponents and baselines --------------------------------------------------------------------------
def pilot_policy(name: str, params: ArenaParams | None = None) -> TeamPolicy:
    """A fixed pilot of the core (random | scripted | idle) as a TeamPolicy."""
    from uav_duel_sim.core.pilots import PILOTS

    if name not in PILOTS:
        raise ValueError(f"opponent: unknown pilot {name!r} (have {sorted(PILOTS)})")
    pilot = PILOTS[name]

    def act(obs: np.ndarray, rng: np.random.Generator, cooldown: np.ndarray | None = None) -> np.ndarray:
        return np.asarray(pilot(obs, rng, params, cooldown=cooldown), dtype=np.int64)

    return act


def file_policy(
    path: str | Path, greedy: bool = True, mirrored: bool = False, params: ArenaParams | None = None
) -> TeamPolicy:
    """A frozen policy file as obs (E, K, O) -> actions (E, K).

    Raw (`mirrored=False`): the k-th UAV flies the file's k-th actor (cycling if the file has fewer) on its
    observation as is; the layout is self-first, so red actors fit blue UAVs, but the positions are
    absolute, so a red-trained file flying blue sees a side of the arena it never trained on.
    `mirrored=True` (for a red-trained file flying blue): the game turned by 180 degrees
    (`mirror_observations`, docs/arena-spec.md §4), UAV k flying actor K-1-k, exactly as red flew it; the
    file must have one actor per UAV of the team it flies (`params`: team sizes, default 3v3).
    """
    from uav_duel_agents.policy_file import load_policy

    actors = list(load_policy(path).actors.values())
    if mirrored:
        p = params or ArenaParams()
        n_team, n_opp = p.n_blue, p.n_red
        if len(actors) != n_team:
            raise ValueError(f"{path}: has {len(actors)} actors, the mirrored team needs {n_team}")

    def act(obs: np.ndarray, rng: np.random.Generator, cooldown: np.ndarray | None = None) -> np.ndarray:
        k_all = obs.shape[1]
        if mirrored:
            obs = mirror_observations(obs, n_team, n_opp)
        out = np.empty(obs.shape[:2], np.int64)
        for k in range(k_all):
            actor = actors[k_all - 1 - k] if mirrored else actors[k % len(actors)]
            out[:, k] = actor.greedy(obs[:, k]) if greedy else actor.sample(obs[:, k], 1.0, rng)
        return out

    return act


def make_opponent(spec: str, params: ArenaParams | None = None) -> TeamPolicy:
    """Opponent from a TrainConfig.opponent string (pilot name, policy:FILE, policy-mirrored:FILE)."""
    if spec.startswith(MIRRORED_PREFIX):
        return file_policy(spec[len(MIRRORED_PREFIX) :], mirrored=True, params=params)
    if spec.startswith(POLICY_PREFIX):
        return file_policy(spec[len(POLICY_PREFIX) :])
    return pilot_policy(spec, params)


def evaluate(
    red: TeamPolicy,
    blue: TeamPolicy,
    episodes: int,
    seed: int,
    params: ArenaParams | None = None,
    n_envs: int = 50,
) -> dict[str, float]:
    """Win/draw rates and mean team returns of two fixed policies (e.g. idle or random red vs random blue):
    the baseline a win rate against random must be compared with."""
    p = params or ArenaParams()
    n_envs = min(n_envs, episodes)
    arena = BatchArena(p, n_envs=n_envs, seed=seed)
    rng = np.random.default_rng([seed, 7])
    wins = draws = n = 0
    red_ret: list[float] = []
    blue_ret: list[float] = []
    r = p.n_red
    while n < episodes:
        obs = arena.reset()
        for _ in range(p.t_max):
            cool = arena.state.cooldown
            act = np.concatenate(
                [red(obs[:, :r], rng, cool[:, :r]), blue(obs[:, r:], rng, cool[:, r:])], axis=1
            )
            obs = arena.step(act).obs
        w = arena.winner()
        take = min(n_envs, episodes - n)
        wins += int((w[:take] == WIN_RED).sum())
        draws += int((w[:take] == 2).sum())
        tr = arena.team_returns()[:take]
        red_ret += tr[:, 0].tolist()
        blue_ret += tr[:, 1].tolist()
        n += take
    return {
        "win_rate": wins / n,
        "draw_rate": draws / n,
        "red_return": float(np.mean(red_ret)),
        "blue_return": float(np.mean(blue_ret)),
        "episodes": n,
    }


# --- the trainer ----------------------------------------------------------------------------------------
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
CSV_FIELDS_TAIL = ["red_hits", "blue_hits", "red_misses", "tau_exp", "win_rate_200", "updates", "wall_time_s"]


class Trainer:
    """Headless training loop over one BatchArena; see the module docstring."""

    def __init__(
        self, cfg: TrainConfig, out_dir: str | Path | None = None, command: str | None = None
    ) -> None:
        self.cfg = cfg
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.command = command if command is not None else shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]])
        torch.set_num_threads(cfg.torch_threads)
        self.params = ArenaParams.from_dict(cfg.arena)
        p = self.params
        self.names = uav_names(p.n_red, p.n_blue)
        self.n_red = p.n_red
        self.arena = BatchArena(p, n_envs=cfg.n_envs, seed=cfg.seed)
        self.algo = MADDPG(cfg.learner, p.n_red, p.n_blue, p.obs_dim, N_ACTIONS, seed=cfg.seed)
        lc = cfg.learner
        self.buffer = ReplayBuffer(lc.buffer_size, p.n_agents, p.obs_dim)
        self.sample_rng = np.random.default_rng([cfg.seed, 1])
        self.opponent_rng = np.random.default_rng([cfg.seed, 2])
        self.opponent = make_opponent(cfg.opponent, p)
        self.block = 0  # blocks of n_envs episodes done
        self.credit = 0.0  # unspent update credit
        self.collected = 0  # transitions collected
        self.wall_s = 0.0  # wall time of finished blocks (kept across resumes)
        self.history: list[dict[str, Any]] = []
        self._writer: Any = None
        self._csv_path = self.out_dir / "episodes.csv" if self.out_dir else None

    # -- sampling helpers shared with meta ------------------------------------------------------------
    def _sample(self, recent: int | None = None) -> dict[str, torch.Tensor]:
        return self.buffer.sample(self.cfg.learner.batch_size, self.sample_rng, recent=recent)

    def _sample_recent(self) -> dict[str, torch.Tensor]:
        return self._sample(recent=self.cfg.learner.meta_recent_episodes * self.params.t_max)

    # -- one block of n_envs episodes -----------------------------------------------------------------
    def run_block(self) -> list[dict[str, Any]]:
        """Play n_envs episodes in lockstep, learning as the update ratio allows; returns their CSV rows."""
        cfg, lc, p = self.cfg, self.cfg.learner, self.params
        t0 = time.perf_counter()
        seed = int(np.random.SeedSequence([cfg.seed, 3, self.block]).generate_state(1)[0])
        obs = self.arena.reset(seed=seed)
        r, e = self.n_red, cfg.n_envs
        metrics_acc: dict[str, float] = {}
        n_up = 0
        versions = np.zeros((e, p.n_agents), np.uint32)
        for _ in range(p.t_max):
            tau = self.algo.tau_exp
            a_red = self.algo.act(obs[:, :r], tau)
            a_blue = self.opponent(obs[:, r:], self.opponent_rng, self.arena.state.cooldown[:, r:])
            actions = np.concatenate([a_red, a_blue], axis=1)
            res = self.arena.step(actions)
            versions[:, :r] = min(self.algo.updates + 1, 2**32 - 1)
            self.buffer.add(obs, actions, res.rewards, res.obs, res.terminated, res.truncated, versions)
            self.collected += e
            if len(self.buffer) >= max(lc.warmup_steps, lc.batch_size):
                self.credit += e * lc.updates_per_step
                while self.credit >= 1.0:
                    m = self.algo.update(self._sample())
                    self.credit -= 1.0
                    n_up += 1
                    for k, v in m.items():
                        metrics_acc[k] = metrics_acc.get(k, 0.0) + v
            obs = res.obs
        st = self.arena.state
        winners = self.arena.winner()
        team = self.arena.team_returns()
        dt = time.perf_counter() - t0
        self.wall_s += dt
        rows = []
        for k in range(e):
            sched = self.algo.end_episode(bool(winners[k] == WIN_RED))
            row: dict[str, Any] = {
                "episode": self.algo.episodes,
                "win": int(winners[k] == WIN_RED),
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
                tau_exp=float(sched["tau_exp"]),
                win_rate_200=float(sched["win_rate"]),
                updates=self.algo.updates,
                wall_time_s=round(self.wall_s, 3),
            )
            rows.append(row)
        self.algo.maybe_meta_update(self._sample_recent)
        self.block += 1
        self._log_block(rows, metrics_acc, n_up, dt)
        return rows

    # -- logging ----------------------------------------------------------------------------------------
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
            self._writer.add_scalar("episode/win_rate_200", last["win_rate_200"], ep)
            self._writer.add_scalar("episode/tau_exp", last["tau_exp"], ep)
            self._writer.add_scalar("episode/red_return", np.mean([x["red_return"] for x in rows]), ep)
            self._writer.add_scalar("episode/blue_return", np.mean([x["blue_return"] for x in rows]), ep)
            self._writer.add_scalar("episode/red_hits", np.mean([x["red_hits"] for x in rows]), ep)
            self._writer.add_scalar("speed/updates_per_s", n_up / dt if dt > 0 else 0.0, ep)
            for k, v in acc.items():
                self._writer.add_scalar(f"update/{k}", v / max(n_up, 1), ep)

    # -- checkpoints --------------------------------------------------------------------------------------
    def checkpoint(self, path: str | Path, include_buffer: bool | None = None) -> Path:
        """Everything needed to continue this run exactly (the buffer only if asked / configured)."""
        inc = self.cfg.keep_buffer_in_checkpoint if include_buffer is None else include_buffer
        state = {
            "kind": "headless-trainer",
            "train_config": self.cfg.to_dict(),
            "algo": self.algo.state_json(),
            "trainer": {
                "block": self.block,
                "credit": self.credit,
                "collected": self.collected,
                "wall_s": self.wall_s,
                "sample_rng": rng_state(self.sample_rng),
                "opponent_rng": rng_state(self.opponent_rng),
            },
            "buffer": self.buffer.state_meta() if inc else None,
        }
        buf = self.buffer.state_arrays() if inc else None
        return save_checkpoint(path, self.algo.state_tensors(), state, buf)

    def restore(self, path: str | Path) -> None:
        """Continue from a checkpoint written by `checkpoint` (same config required)."""
        ck = load_checkpoint(path)
        st = ck.state
        if st.get("kind") != "headless-trainer":
            raise CheckpointError(f"{path}: not a headless-trainer checkpoint (kind={st.get('kind')!r})")
        saved = st.get("train_config", {})
        mine = self.cfg.to_dict()
        for key in ("algo", "seed", "n_envs", "opponent", "learner", "arena"):
            if saved.get(key) != mine.get(key):
                raise CheckpointError(
                    f"{path}: {key} differs: checkpoint {saved.get(key)!r}, run {mine.get(key)!r}"
                )
        try:
            self.algo.load_state(ck.tensors, st["algo"])
            tr = st["trainer"]
            block, credit, collected = tr["block"], tr["credit"], tr["collected"]
            if not (isinstance(block, int) and block >= 0 and isinstance(collected, int) and collected >= 0):
                raise ValueError("trainer.block/collected must be non-negative integers")
            if not (isinstance(credit, int | float) and math.isfinite(credit)):
                raise ValueError("trainer.credit must be a finite number")
            sample_rng = restore_rng(tr["sample_rng"], "trainer.sample_rng")
            opponent_rng = restore_rng(tr["opponent_rng"], "trainer.opponent_rng")
            if ck.buffer is not None:
                if not isinstance(st.get("buffer"), dict):
                    raise ValueError("buffer metadata missing")
                self.buffer.load_state(st["buffer"], ck.buffer)
        except (KeyError, TypeError, ValueError) as e:
            raise CheckpointError(f"{path}: inconsistent checkpoint: {e}") from None
        self.block, self.credit, self.collected = block, float(credit), collected
        self.wall_s = float(tr.get("wall_s", 0.0))
        self.sample_rng, self.opponent_rng = sample_rng, opponent_rng
        if ck.buffer is None:
            log.warning("%s has no replay buffer: training resumes with an empty buffer (new warm-up)", path)
        log.info("resumed from %s at episode %d, %d updates", path, self.algo.episodes, self.algo.updates)

    # -- export -------------------------------------------------------------------------------------------
    def export_policy(self, path: str | Path) -> Path:
        """The red actors in the agents' policy-file format, with provenance."""
        from uav_duel_agents.policy_file import save_policy

        actors = {self.names[i]: self.algo.export_actor_tensors(i) for i in range(self.n_red)}
        meta = {
            "algorithm": self.cfg.algo,
            "obs_layout": OBS_LAYOUT,
            "action_map": ACTION_MAP,
            "policy_version": self.algo.updates,
            "provenance": {
                "command": self.command,
                "seed": self.cfg.seed,
                "episodes": self.algo.episodes,
                "updates": self.algo.updates,
                "opponent": self.cfg.opponent,
                # None before the first episode ends (the window is empty; JSON has no NaN)
                "final_win_rate_200": self.algo.schedule.win_rate if self.algo.episodes else None,
                "git_commit": _git_commit(),
                "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            },
            "learner_config": self.cfg.learner.to_dict(),
            "arena_params": self.params.to_dict(),
        }
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        save_policy(path, actors, meta)
        return path

    # -- the whole run --------------------------------------------------------------------------------------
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
        try:
            while self.algo.episodes < target:
                u0, t0 = self.algo.updates, time.perf_counter()
                rows = self.run_block()
                ups = (self.algo.updates - u0) / max(time.perf_counter() - t0, 1e-9)
                if bar is not None:
                    bar.update(len(rows))
                    bar.set_postfix(w200=f"{rows[-1]['win_rate_200']:.3f}", tau=f"{rows[-1]['tau_exp']:.3f}",
                                    ups=f"{ups:.0f}", upd=self.algo.updates)  # fmt: skip
                every = cfg.checkpoint_every
                if self.out_dir is not None and every and self.algo.episodes - last_ckpt >= every:
                    self.checkpoint(self.out_dir / "checkpoints" / f"ckpt-{self.algo.episodes:07d}")
                    last_ckpt = self.algo.episodes
        finally:
            if bar is not None:
                bar.close()
        policy_path = None
        if self.out_dir is not None:
            self.checkpoint(self.out_dir / "checkpoints" / f"ckpt-{self.algo.episodes:07d}")
            policy_path = self.export_policy(self.out_dir / "policy.safetensors")
            if self._writer is not None:
                self._writer.flush()
        return TrainResult(
            episodes=self.algo.episodes,
            updates=self.algo.updates,
            win_rate=self.algo.schedule.win_rate,
            wall_s=self.wall_s,
            out_dir=self.out_dir,
            policy_path=policy_path,
            history=self.history,
        )

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def train(
    cfg: TrainConfig,
    out_dir: str | Path | None = None,
    resume: str | Path | None = None,
    progress: bool = True,
    command: str | None = None,
) -> TrainResult:
    """Run a whole headless training (the function experiments and the demo call)."""
    trainer = Trainer(cfg, out_dir, command=command)
    try:
        if resume is not None:
            trainer.restore(resume)
        return trainer.run(progress=progress)
    finally:
        trainer.close()


def _git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, cwd=Path(__file__).parent
        )
        return out.stdout.strip() if out.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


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
    ap.add_argument("--algo", choices=sorted(ALGORITHMS), default=None, help="default: cm-maddpg")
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
    log.info("training %s for %d episodes, seed %d, %d envs, opponent %s -> %s",
             cfg.algo, cfg.episodes, cfg.seed, cfg.n_envs, cfg.opponent, args.out)  # fmt: skip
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
