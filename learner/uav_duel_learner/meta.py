"""Meta-strategy of section 2.2.2: the Reptile meta-update and the adaptive schedule.

Three pieces, each a small pure object so that it can be tested against its formula:

- `tau_exp_from_win_rate`: Eq. (25), tau_exp = tau_0 * 1/2 * (1 + exp(-rho (W200 - eta))), clipped to
  [tau_exp_min, tau_exp_max]. Low win rate -> hotter behaviour policy, high win rate -> colder.
- `AdaptiveSchedule`: the sliding W200 window, tau_exp, and the loss weight from the batch TD-error
  variance. The paper names the input (Var) but prints no rule; ours (docs/learner.md):
      lambda_t = entropy_coef * clip(Var_batch(delta) / EMA(Var(delta)), w_min, w_max)
  i.e. the actor's entropy weight rises while the critic is surprised (TD errors more spread than usual:
  its Q estimates are unreliable, so the policy should not commit to them) and falls when it has settled.
  It acts on the actor loss because Adam is invariant to a scale of a whole loss: weighting the critic loss
  alone would change nothing.
- `reptile_step`: theta <- theta + beta * (theta_fast - theta), theta_fast from an inner loop run by a
  caller-given closure on a copy of theta. With meta off the schedule is fixed (tau_exp = tau_0, lambda =
  entropy_coef) and Reptile never runs.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import torch
from torch import Tensor

from .config import LearnerConfig


def tau_exp_from_win_rate(
    w200: float, tau0: float, rho: float, eta: float, lo: float = 0.0, hi: float = math.inf
) -> float:
    """Eq. (25) of the paper, clipped to [lo, hi]."""
    z = -rho * (w200 - eta)
    z = min(z, 700.0)  # exp overflow guard; the clip makes the exact value irrelevant there
    return float(min(max(tau0 * 0.5 * (1.0 + math.exp(z)), lo), hi))


class AdaptiveSchedule:
    """Exploration temperature and actor entropy weight; state is JSON-able for checkpoints."""

    def __init__(self, cfg: LearnerConfig) -> None:
        self.cfg = cfg
        self.wins: deque[int] = deque(maxlen=cfg.win_window)
        self.var_ema: float | None = None
        self.last_var = 0.0

    @property
    def win_rate(self) -> float:
        """Sliding win rate over the last `win_window` episodes (NaN before the first episode)."""
        return sum(self.wins) / len(self.wins) if self.wins else float("nan")

    @property
    def tau_exp(self) -> float:
        """Behaviour temperature: tau_0 when meta is off or no episode has ended yet, else Eq. (25)."""
        c = self.cfg
        if not c.meta or not self.wins:
            return c.tau0
        return tau_exp_from_win_rate(self.win_rate, c.tau0, c.rho, c.eta, c.tau_exp_min, c.tau_exp_max)

    def end_episode(self, win: bool) -> None:
        self.wins.append(1 if win else 0)

    def observe_td_var(self, td_var: float) -> None:
        """Fold one batch's TD-error variance into the running mean (after the update that used it)."""
        if not self.cfg.meta or not math.isfinite(td_var):
            return
        self.last_var = td_var
        if self.var_ema is None:
            self.var_ema = td_var
        else:
            self.var_ema += self.cfg.var_ema * (td_var - self.var_ema)

    def state(self) -> dict[str, Any]:
        return {"wins": list(self.wins), "var_ema": self.var_ema, "last_var": self.last_var}

    def load_state(self, st: dict[str, Any]) -> None:
        wins = st["wins"]
        if not isinstance(wins, list) or not all(w in (0, 1) for w in wins):
            raise ValueError("schedule.wins must be a list of 0/1")
        var_ema = st["var_ema"]
        if var_ema is not None and not isinstance(var_ema, int | float):
            raise ValueError("schedule.var_ema must be a number or null")
        self.wins = deque((int(w) for w in wins), maxlen=self.cfg.win_window)
        self.var_ema = None if var_ema is None else float(var_ema)
        self.last_var = float(st.get("last_var", 0.0))


def entropy_weight_rule(td_var: Tensor, ema: Tensor, cfg: LearnerConfig) -> Tensor:
    """lambda_t = entropy_coef * clip(Var(delta) / EMA(Var(delta)), w_min, w_max); EMA <= 0 (none yet) -> 1.

    Tensor in, tensor out (no host sync): it runs inside the update's loss function.
    """
    ratio = torch.where(ema > 0, td_var / ema.clamp(min=1e-12), torch.ones_like(td_var))
    return cfg.entropy_coef * ratio.clamp(cfg.entropy_weight_min, cfg.entropy_weight_max)


@torch.no_grad()
def reptile_step(params: Sequence[Tensor], inner_loop: Callable[[], None], beta: float) -> list[Tensor]:
    """Reptile: run `inner_loop()` (which trains `params` in place), then set theta + beta (theta_fast - theta).

    Returns the deltas theta_fast - theta (for logging). The inner loop's own optimiser state is the
    caller's business; the outer optimisers (Adam) are untouched.
    """
    theta = [p.detach().clone() for p in params]
    with torch.enable_grad():
        inner_loop()
    deltas = []
    for p, t0 in zip(params, theta, strict=True):
        delta = p.detach() - t0
        p.copy_(t0 + beta * delta)
        deltas.append(delta)
    return deltas
