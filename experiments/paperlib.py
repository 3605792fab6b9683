"""Pure helpers of the paper-reproduction scripts: protocols, run directories, resuming, statistics.

No training and no plotting here, so tests (tests/experiments/) can check every rule on tiny synthetic data:

* a protocol file (protocols/*.yaml) fixes the algorithms, the seeds and every trainer/learner/arena field;
  `run_config` turns it into the exact TrainConfig dict of one (algorithm, seed) run;
* each run lives in `<results>/<protocol>/<algo>/seed<k>/`: `config.yaml` (what it trains with),
  `episodes.csv` (the trainer's per-episode log), `checkpoints/` (not committed), `policy.safetensors`,
  and `done.json` once finished. `plan_run` decides skip / resume / fresh start from what is on disk;
  `truncate_csv` drops the rows a killed run logged after its last checkpoint, so a resumed run's CSV
  has every episode exactly once;
* `mean_ci` (Student-t interval over seeds), `convergence_episode` (first episode at which the trailing
  200-episode win rate reaches a threshold) and `final_mean` (mean over the last part of training) are
  the numbers of Table 4.
"""

from __future__ import annotations

import csv
import gzip
import json
import math
import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from uav_duel_learner.ratings import ELO_SCALE, elo_ratings  # noqa: F401 (the league's fit; the pool uses it too)
from uav_duel_sim.bag.analysis import moving_average  # the one definition (trailing W200 mean)

PROTOCOL_KEYS = {"name", "description", "algorithms", "seeds", "train", "learner", "arena"}
DONE_FILE = "done.json"
CSV_FILE = "episodes.csv"
CSV_GZ = "episodes.csv.gz"  # a finished run's CSV, compressed by run_paper (long runs: ~9 MB -> ~2 MB)
CONFIG_FILE = "config.yaml"
CKPT_DIR = "checkpoints"

#: Table 4 of the paper: final win rate (mean of the last 5,000 of 30,000 episodes), average red team reward.
PAPER_TABLE4: dict[str, tuple[float, float]] = {
    "maddpg": (0.73, -0.12),
    "critic-maddpg": (0.81, 0.24),
    "meta-maddpg": (0.89, 0.51),
    "cm-maddpg": (0.97, 1.08),
}


# --- protocols ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Protocol:
    """A parsed protocol file."""

    name: str
    description: str
    algorithms: tuple[str, ...]
    seeds: tuple[int, ...]
    train: dict[str, Any]
    learner: dict[str, Any]
    arena: dict[str, Any]
    path: Path | None = None


def load_protocol(path: str | Path) -> Protocol:
    """Read a protocol YAML; unknown keys and malformed fields raise ValueError naming them."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{path}: not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: top level must be a mapping")
    unknown = sorted(set(data) - PROTOCOL_KEYS)
    if unknown:
        raise ValueError(f"{path}: unknown protocol key(s): {', '.join(unknown)}")
    name = data.get("name")
    if not isinstance(name, str) or not name or "/" in name:
        raise ValueError(f"{path}: name: must be a non-empty string without '/', got {name!r}")
    algos = data.get("algorithms")
    if not isinstance(algos, list) or not algos or not all(isinstance(a, str) for a in algos):
        raise ValueError(f"{path}: algorithms: must be a non-empty list of names")
    seeds = data.get("seeds")
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)
    ):
        raise ValueError(f"{path}: seeds: must be a non-empty list of non-negative integers")
    sections = {}
    for key in ("train", "learner", "arena"):
        val = data.get(key) or {}
        if not isinstance(val, dict):
            raise ValueError(f"{path}: {key}: must be a mapping")
        sections[key] = dict(val)
    for key in ("algo", "seed", "learner", "arena"):
        if key in sections["train"]:
            raise ValueError(f"{path}: train.{key}: set it in the protocol's own '{key}' entry, not in train")
    return Protocol(
        name=name,
        description=str(data.get("description", "")),
        algorithms=tuple(algos),
        seeds=tuple(seeds),
        train=sections["train"],
        learner=sections["learner"],
        arena=sections["arena"],
        path=path,
    )


def run_config(protocol: Protocol, algo: str, seed: int) -> dict[str, Any]:
    """The TrainConfig dict (the trainer's --config YAML) of one run of a protocol.

    `{algo}` and `{seed}` in `train.opponent` become the run's own: one protocol can train every
    (algorithm, seed) against a policy of the same algorithm and seed, e.g. the previous generation of a
    self-play chain (`policy-mirrored:experiments/results/selfplay_g1/{algo}/seed{seed}/policy.safetensors`).
    """
    out: dict[str, Any] = {"algo": algo, "seed": int(seed), **protocol.train}
    if isinstance(out.get("opponent"), str):
        out["opponent"] = out["opponent"].replace("{algo}", algo).replace("{seed}", str(int(seed)))
    out["learner"] = dict(protocol.learner)
    out["arena"] = dict(protocol.arena)
    return out


def finished_policies(
    results: str | Path, protocols: Sequence[str], protocols_dir: str | Path
) -> list[tuple[str, str, int, Path]]:
    """(protocol, algo, seed, policy file) of every finished 3v3 run (done.json and a policy file) of the
    protocols (names in `protocols_dir`, or YAML paths), in protocol, algorithm, seed order. Protocols of
    another game (an `arena:` section) are left out: their policies cannot meet these."""
    out = []
    for name in protocols:
        proto = load_protocol(name if str(name).endswith(".yaml") else Path(protocols_dir) / f"{name}.yaml")
        if proto.arena:
            continue
        for algo in proto.algorithms:
            for seed in proto.seeds:
                rdir = run_dir(results, proto.name, algo, seed)
                pol = rdir / "policy.safetensors"
                if (rdir / DONE_FILE).is_file() and pol.is_file():
                    out.append((proto.name, algo, int(seed), pol))
    return out


def run_dir(results: str | Path, protocol: str, algo: str, seed: int) -> Path:
    """Where one run's files live."""
    return Path(results) / protocol / algo / f"seed{int(seed)}"


# --- resuming ------------------------------------------------------------------------------------------
def latest_checkpoint(rdir: str | Path) -> tuple[Path, int] | None:
    """The newest complete checkpoint of a run and its episode count (names `ckpt-<episode>`), or None.

    Temporary directories of an interrupted write start with '.' and are skipped; the trainer renames a
    checkpoint into place only once it is complete.
    """
    cdir = Path(rdir) / CKPT_DIR
    if not cdir.is_dir():
        return None
    best: tuple[Path, int] | None = None
    for p in cdir.iterdir():
        if not p.is_dir() or p.name.startswith(".") or not p.name.startswith("ckpt-"):
            continue
        try:
            ep = int(p.name[len("ckpt-") :])
        except ValueError:
            continue
        if not (p / "state.json").is_file():
            continue
        if best is None or ep > best[1]:
            best = (p, ep)
    return best


@dataclass(frozen=True)
class RunPlan:
    """What the runner does with one run directory."""

    action: str  # "skip" (finished) | "resume" | "fresh"
    checkpoint: Path | None = None
    episode: int = 0  # episodes already done (resume)


def plan_run(rdir: str | Path, episodes: int) -> RunPlan:
    """Skip a finished run, resume a half-done one from its newest checkpoint, else start fresh.

    Finished means done.json exists and says at least `episodes` episodes (a protocol that was made
    longer turns a finished run back into a resumable one, if it still has its last checkpoint).
    """
    rdir = Path(rdir)
    ck = latest_checkpoint(rdir)
    done = rdir / DONE_FILE
    if done.is_file():
        try:
            info = json.loads(done.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"{done}: not valid JSON: {e}") from None
        if int(info.get("episodes", 0)) >= episodes:
            return RunPlan("skip", None, int(info["episodes"]))
    if ck is not None:
        if ck[1] >= episodes and done.is_file():
            return RunPlan("skip", None, ck[1])
        return RunPlan("resume", ck[0], ck[1])
    return RunPlan("fresh")


def truncate_csv(path: str | Path, max_episode: int) -> int:
    """Keep only the header and the rows with episode <= max_episode (atomically); returns rows kept.

    A run killed between checkpoints has logged episodes its checkpoint does not contain; the resumed run
    logs them again, so they must go first. A missing file is fine (0 rows).
    """
    path = Path(path)
    if not path.exists():
        return 0
    with path.open(newline="") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            path.unlink()
            return 0
        if "episode" not in header:
            raise ValueError(f"{path}: no 'episode' column in the header")
        col = header.index("episode")
        kept = [row for row in reader if len(row) == len(header) and int(row[col]) <= max_episode]
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    with os.fdopen(fd, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(kept)
    os.replace(tmp, path)
    return len(kept)


# --- reading logs ---------------------------------------------------------------------------------------
TEXT_COLUMNS = ("result", "opponent")  # the trainer CSV's non-numeric columns


def episodes_path(rdir: str | Path) -> Path | None:
    """A run's episode log: episodes.csv while it runs, episodes.csv.gz once finished; None if neither."""
    for name in (CSV_FILE, CSV_GZ):
        p = Path(rdir) / name
        if p.is_file():
            return p
    return None


def compress_episodes(rdir: str | Path) -> Path | None:
    """Replace a finished run's episodes.csv by episodes.csv.gz (reproducible bytes: no name, no time)."""
    src = Path(rdir) / CSV_FILE
    if not src.is_file():
        return None
    dst = Path(rdir) / CSV_GZ
    tmp = dst.with_name(dst.name + ".tmp")
    with (
        src.open("rb") as fin,
        tmp.open("wb") as raw,
        gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0) as gz,
    ):
        shutil.copyfileobj(fin, gz)
    tmp.replace(dst)
    src.unlink()
    return dst


def read_episodes(path: str | Path) -> dict[str, np.ndarray]:
    """A trainer CSV (or its .gz) as columns (floats; the text columns 'result' and 'opponent' as strings)."""
    path = Path(path)
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", newline="") as f:
        rows = list(csv.DictReader(f))
    # a run being written may end in a half line; only complete rows count
    rows = [r for r in rows if None not in r and all(v not in (None, "") for v in r.values())]
    if not rows:
        return {}
    out: dict[str, np.ndarray] = {}
    for key in rows[0]:
        vals = [r[key] for r in rows]
        if key in TEXT_COLUMNS:
            out[key] = np.array(vals)
        else:
            out[key] = np.array([float(v) for v in vals])
    ep = out.get("episode")
    if ep is not None and ep.size and not np.array_equal(ep, np.arange(1, ep.size + 1)):
        raise ValueError(f"{path}: episodes are not 1..N exactly once (a resumed run was not truncated?)")
    return out


# --- statistics -----------------------------------------------------------------------------------------
def convergence_episode(
    wins: Sequence[float] | np.ndarray, threshold: float, window: int = 200
) -> int | None:
    """First episode (1-based) at which the trailing `window`-episode win rate reaches `threshold`.

    Only full windows count (episode >= window): the first few episodes of a partial window would
    otherwise "converge" on one lucky win. None if never reached.
    """
    w = np.asarray(wins, dtype=np.float64)
    if w.size < window:
        return None
    ma = moving_average(w, window)[window - 1 :]
    hit = np.nonzero(ma >= threshold - 1e-12)[0]
    return int(hit[0]) + window if hit.size else None


def final_mean(x: Sequence[float] | np.ndarray, fraction: float = 0.25) -> float:
    """Mean over the last `fraction` of training (the paper: last 5,000 of 30,000 episodes = 1/6)."""
    a = np.asarray(x, dtype=np.float64)
    if a.size == 0:
        return math.nan
    n = max(1, round(a.size * fraction))
    return float(a[-n:].mean())


def t_quantile_975(dof: int) -> float:
    """Two-sided 95% Student-t quantile (no scipy in the venv): table for small dof, normal beyond."""
    table = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262,
             10: 2.228, 12: 2.179, 15: 2.131, 20: 2.086, 30: 2.042}  # fmt: skip
    if dof < 1:
        raise ValueError(f"dof: {dof} must be >= 1")
    if dof in table:
        return table[dof]
    if dof > 30:
        return 1.960 + 2.4 / dof  # within 0.002 of the exact quantile for dof > 30
    lower = max(k for k in table if k < dof)
    upper = min(k for k in table if k > dof)
    f = (1 / dof - 1 / upper) / (1 / lower - 1 / upper)  # interpolate in 1/dof
    return table[upper] + f * (table[lower] - table[upper])


def mean_ci(values: Sequence[float]) -> tuple[float, float, int]:
    """Mean and the half-width of its 95% Student-t interval over seeds; (mean, nan, 1) for one value."""
    v = np.asarray([x for x in values if not math.isnan(x)], dtype=np.float64)
    n = int(v.size)
    if n == 0:
        return math.nan, math.nan, 0
    m = float(v.mean())
    if n == 1:
        return m, math.nan, 1
    half = t_quantile_975(n - 1) * float(v.std(ddof=1)) / math.sqrt(n)
    return m, half, n


def fmt_ci(m: float, half: float, digits: int = 2) -> str:
    """'0.81 ± 0.05' (or just the mean when the interval is undefined)."""
    if math.isnan(m):
        return "-"
    if math.isnan(half):
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} ± {half:.{digits}f}"


def band_over_seeds(curves: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and min/max across seeds of equally long curves, cut to the shortest (partial runs)."""
    n = min(len(c) for c in curves)
    a = np.stack([np.asarray(c[:n], dtype=np.float64) for c in curves])
    return a.mean(axis=0), a.min(axis=0), a.max(axis=0)
