"""Opponent schedules: phases of opponents by episode count, each phase's arenas split between them by weight.

PURE (numpy; no ROS, no torch). One definition for the places that play a schedule:

- the learner's curriculum (`TrainConfig.curriculum`, headless; its specs also name policy files and the
  self-play pool, which the learner adds to the validation);
- an arena node's `opponent_schedule` and the agent nodes flying it (`pilot_schedule`): the blue team of a
  distributed run whose opponents change as training goes on.

A schedule is a list of phases `{episodes: N | null, opponents: SPEC | {SPEC: weight, ...}}`, N the phase's
length in episodes (only the last may be open-ended, null). The episodes of one round of an arena node with N
arenas (or one block of the headless trainer) start together, so one phase serves them all: the phase of
the round's first episode id. Its arenas are split between the phase's opponents in proportion to the
weights, as contiguous slices in the order the opponents are listed (`split_counts`).

A phase may also end on a gate, `until_red_hits: H`: after the first block whose red team hits H times per
episode on average (then `episodes`, if given, is its longest length). A gate depends on how training goes,
not on the episode count, so it needs someone who sees the hits to keep the place (`ScheduleState`): the
headless trainer's curriculum, or an arena node with N arenas (`opponent_schedule`), which announces the
phase in every ArenaStateBatch for the blue agents to follow. Without gates `phase_index` (the episode-count
rule) is enough.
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


class ScheduleState:
    """Where a run is in a schedule with gates: the current phase and the episode count it began at.

    `observe_block` after every block (the headless trainer) or round (an arena node with N arenas) of
    episodes: the phase advances when its `episodes` are done or its gate `until_red_hits` is met by the
    block's mean red hits per episode (at most one phase per block). The learner's curriculum and the arena
    node's `opponent_schedule` both keep their place in the schedule with this."""

    def __init__(self, phases: Sequence[Phase]) -> None:
        self.phases = tuple(phases)
        self.phase = 0
        self.phase_start = 0

    def observe_block(self, episodes: int, red_hits: float) -> str:
        """`episodes` done in all, the block's mean red hits per episode: "" (same phase), or why the phase
        advanced ("length" or "gate")."""
        if self.phase >= len(self.phases) - 1:
            return ""
        ph = self.phases[self.phase]
        gate = ph.until_red_hits is not None and red_hits >= ph.until_red_hits
        if gate or (ph.episodes is not None and episodes - self.phase_start >= ph.episodes):
            self.phase += 1
            self.phase_start = episodes
            return "gate" if gate else "length"
        return ""

    def state(self) -> dict[str, int]:
        return {"phase": self.phase, "phase_start": self.phase_start}

    def load_state(self, st: dict[str, Any]) -> None:
        ph, start = st.get("phase"), st.get("phase_start")
        for k, v in (("phase", ph), ("phase_start", start)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"schedule.{k}: {v!r} is not a non-negative integer")
        if ph >= len(self.phases):
            raise ValueError(f"schedule.phase: {ph} but the schedule has {len(self.phases)} phases")
        self.phase, self.phase_start = ph, start


def parse_pilot_schedule(data: Any, gates: bool = False, what: str = "pilot_schedule") -> tuple[Phase, ...]:
    """A schedule of the core's pilots (parsed YAML: the nodes read their parameter's text): a pilot-flying
    agent's `pilot_schedule`, the arena node's `opponent_schedule` (`gates`: the arena evaluates them and
    announces the phase). ValueError naming what is wrong."""
    from .pilots import PILOTS

    phases = parse_schedule(data, lambda spec: spec in PILOTS, what, f"one of {sorted(PILOTS)}", gates)
    if phases is None:
        raise ValueError(f"{what}: needs a non-empty schedule")
    return phases
