"""Opponent schedules: phases of opponents by episode count, each phase's arenas split between them by weight.

PURE (no ROS, no torch). One definition for the two places that play a schedule:

- the learner's curriculum (`TrainConfig.curriculum`, headless; its specs also name policy files and the
  self-play pool, which the learner adds to the validation);
- a batched agent node flying a pilot schedule (`pilot_schedule`): the blue team of a distributed run whose
  opponents change as training goes on, keyed on the episode ids the arena sends with every state.

A schedule is a list of phases `{episodes: N | null, opponents: SPEC | {SPEC: weight, ...}}`, N the phase's
length in episodes (only the last may be open-ended, null). The episodes of one round of an arena node with N
arenas (or one block of the headless trainer) start together, so one phase serves them all: the phase of
the round's first episode id. Its arenas are split between the phase's opponents in proportion to the
weights, as contiguous slices in the order the opponents are listed (`split_counts`).

A phase of the headless trainer's curriculum may also end on a gate, `until_red_hits: H`: after the first
block whose red team hits H times per episode on average (then `episodes`, if given, is its longest
length). A gate depends on how training goes, not on the episode count, so a batched agent (which sees only
episode ids) refuses it: `phase_index` is the episode-count rule.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Phase:
    """One phase: `episodes` long (None: to the end), opponents (spec, weight) in order."""

    episodes: int | None
    opponents: tuple[tuple[str, float], ...]
    until_red_hits: float | None = (
        None  # a gate: the phase ends after a block with this many red hits/episode
    )


def parse_schedule(
    data: Any, is_spec: Callable[[Any], bool], what: str = "schedule", specs: str = "", gates: bool = False
) -> tuple[Phase, ...] | None:
    """Validate a schedule (a list of phases, see the module docstring); None or [] is no schedule.

    `is_spec` says which opponent specs are allowed here, `specs` names them in the error; `gates`: whether
    phases may end on `until_red_hits` (the headless trainer's curriculum)."""
    if data is None or (isinstance(data, list | tuple) and not data):
        return None
    if not isinstance(data, list | tuple):
        raise ValueError(f"{what}: must be a list of phases")
    phases = []
    for i, ph in enumerate(data):
        if isinstance(ph, Phase):
            ph = _phase_data(ph)
        keys = {"episodes", "opponents", "until_red_hits"}
        if not isinstance(ph, dict) or set(ph) - keys or "opponents" not in ph:
            raise ValueError(
                f"{what}[{i}]: must be a mapping with 'opponents' (and 'episodes', 'until_red_hits')"
            )
        if not gates and ph.get("until_red_hits") is not None:
            raise ValueError(f"{what}[{i}].until_red_hits: a gate is the headless curriculum's (this schedule "
                             "sees episode ids only)")  # fmt: skip
        ep = ph.get("episodes")
        if ep is not None and (isinstance(ep, bool) or not isinstance(ep, int) or ep < 1):
            raise ValueError(f"{what}[{i}].episodes: {ep!r} must be a positive integer or null")
        gate = ph.get("until_red_hits")
        if gate is not None and (isinstance(gate, bool) or not isinstance(gate, int | float) or not gate > 0):
            raise ValueError(f"{what}[{i}].until_red_hits: {gate!r} must be a number > 0 or null")
        if ep is None and gate is None and i != len(data) - 1:
            raise ValueError(f"{what}[{i}].episodes: only the last phase may be open-ended (null)")
        opp = ph["opponents"]
        if isinstance(opp, str):
            opp = {opp: 1.0}
        if not isinstance(opp, dict) or not opp:
            raise ValueError(f"{what}[{i}].opponents: an opponent or a mapping opponent -> weight")
        for spec, w in opp.items():
            if not is_spec(spec):
                raise ValueError(f"{what}[{i}].opponents: {spec!r} must be {specs or 'a known opponent'}")
            if isinstance(w, bool) or not isinstance(w, int | float) or not (math.isfinite(w) and w > 0):
                raise ValueError(f"{what}[{i}].opponents[{spec!r}]: weight {w!r} must be a number > 0")
        phases.append(
            Phase(
                ep, tuple((str(k), float(v)) for k, v in opp.items()), None if gate is None else float(gate)
            )
        )
    return tuple(phases)


def schedule_to_data(phases: Sequence[Phase] | None) -> list[dict[str, Any]] | None:
    """The YAML/JSON form parse_schedule reads back."""
    if phases is None:
        return None
    return [_phase_data(p) for p in phases]


def _phase_data(p: Phase) -> dict[str, Any]:
    d: dict[str, Any] = {"episodes": p.episodes, "opponents": dict(p.opponents)}
    if p.until_red_hits is not None:
        d["until_red_hits"] = p.until_red_hits
    return d


def phase_index(phases: Sequence[Phase], episodes: int) -> int:
    """The phase that the episode with 0-based count `episodes` falls in (the last one after the end)."""
    end = 0
    for i, ph in enumerate(phases):
        if ph.episodes is None:
            return i
        end += ph.episodes
        if episodes < end:
            return i
    return len(phases) - 1


def split_counts(n: int, weights: Sequence[float]) -> list[int]:
    """n arenas split in proportion to weights (largest remainders; every positive weight gets >= 1 when
    n allows). Deterministic, so a resumed run and every agent of a round split the same way."""
    w = np.asarray(weights, np.float64)
    if w.ndim != 1 or len(w) == 0 or (w < 0).any() or w.sum() <= 0:
        raise ValueError(f"weights: {list(weights)} must be non-negative with a positive sum")
    raw = n * w / w.sum()
    counts = np.floor(raw).astype(int)
    for i in np.argsort(-(raw - counts), kind="stable")[: n - counts.sum()]:
        counts[i] += 1
    for i in np.flatnonzero((w > 0) & (counts == 0)):  # a named opponent should be played at all
        j = int(np.argmax(counts))
        if counts[j] > 1:
            counts[j] -= 1
            counts[i] += 1
    return [int(c) for c in counts]


def assignments(
    phases: Sequence[Phase], episodes: int, n: int, phase: int | None = None
) -> list[tuple[str, slice]]:
    """(spec, arena slice) of each opponent of the phase of `episodes` (or of phase index `phase`), over n arenas."""
    ph = phases[phase_index(phases, episodes) if phase is None else phase]
    out, start = [], 0
    for (spec, _), count in zip(ph.opponents, split_counts(n, [w for _, w in ph.opponents]), strict=True):
        out.append((spec, slice(start, start + count)))
        start += count
    return out
