"""One Adam optimiser's parameters, gradients and moments as flat buffers, for the hand-written updates.

`torch.optim.Adam(foreach=True)` over a network's six tensors costs a few hundred microseconds of Python
and dispatch per step; the same arithmetic over one flat buffer is a handful of kernels. `FlatAdam` takes
the parameters and the optimiser's state into flat buffers at the start of an update (`__init__`), steps
them (`clip_and_step`: `nn.utils.clip_grad_norm_` then Adam, the same element-wise formulas as torch's
foreach Adam), and writes them back at its end (`write_back`): between updates the modules and the
`torch.optim.Adam` stay the one source of truth (checkpoints, `load_state`, the reference path).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor


def _views(flat: Tensor, like: list[Tensor]) -> list[Tensor]:
    out, off = [], 0
    for p in like:
        out.append(flat[off : off + p.numel()].view(p.shape))
        off += p.numel()
    return out


class FlatAdam:
    """Adam (no weight decay, no amsgrad: what the learners use) over flat copies of `params`.

    `params` must be the optimiser's parameters in its order (one param group). `p` / `g` are lists of
    views into the flat parameter / gradient buffers, shaped like `params`: the update writes gradients
    into `g` and reads weights from `p`.
    """

    def __init__(self, opt: torch.optim.Adam, params: list[Tensor]) -> None:
        if len(opt.param_groups) != 1 or list(opt.param_groups[0]["params"]) != list(params):
            raise ValueError("FlatAdam: params must be the optimiser's one param group, in its order")
        group = opt.param_groups[0]
        if group["weight_decay"] or group["amsgrad"] or group["maximize"]:
            raise ValueError("FlatAdam: weight decay, amsgrad and maximize are not supported")
        self.opt, self.params = opt, list(params)
        self.lr, (self.beta1, self.beta2), self.eps = float(group["lr"]), group["betas"], float(group["eps"])
        with torch.no_grad():
            self.flat = torch.cat([q.detach().reshape(-1) for q in params])
        self.grad = torch.zeros_like(self.flat)
        self.p, self.g = _views(self.flat, params), _views(self.grad, params)
        states = [opt.state.get(q, {}) for q in params]
        steps = {float(s["step"]) for s in states if "step" in s}
        if len(steps) > 1:
            raise ValueError("FlatAdam: the parameters' Adam steps differ")
        self.step = int(steps.pop()) if steps else 0
        if self.step:
            self.exp_avg = torch.cat([s["exp_avg"].reshape(-1) for s in states])
            self.exp_avg_sq = torch.cat([s["exp_avg_sq"].reshape(-1) for s in states])
        else:
            self.exp_avg, self.exp_avg_sq = torch.zeros_like(self.flat), torch.zeros_like(self.flat)

    def clip_and_step(self, max_norm: float) -> Tensor:
        """Scale the gradient to a total 2-norm of at most `max_norm` (clip_grad_norm_'s rule), then one
        Adam step. Returns the norm before clipping (what clip_grad_norm_ returns)."""
        g = self.grad
        norm = torch.linalg.vector_norm(g, 2.0)
        g.mul_((max_norm / (norm + 1e-6)).clamp_(max=1.0))
        self.step += 1
        self.exp_avg.lerp_(g, 1 - self.beta1)
        self.exp_avg_sq.mul_(self.beta2).addcmul_(g, g, value=1 - self.beta2)
        step_size = self.lr / (1 - self.beta1**self.step)
        denom = self.exp_avg_sq.sqrt().div_(math.sqrt(1 - self.beta2**self.step)).add_(self.eps)
        self.flat.addcdiv_(self.exp_avg, denom, value=-step_size)
        return norm

    @torch.no_grad()
    def write_back(self) -> None:
        """The flat weights into the parameters and the moments into the optimiser's state."""
        for q, v in zip(self.params, self.p, strict=True):
            q.copy_(v)
        if not self.step:
            return
        for q, m, v in zip(self.params, _views(self.exp_avg, self.params), _views(self.exp_avg_sq, self.params),
                           strict=True):  # fmt: skip
            self.opt.state[q] = {"step": torch.tensor(float(self.step)), "exp_avg": m.clone(),
                                 "exp_avg_sq": v.clone()}  # fmt: skip
