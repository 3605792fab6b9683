"""An algorithm's torch state as checkpoint tensors, and back: modules, Adam states, generators.

Both families keep their state the same way (`MADDPG.state_tensors` / `MAPPO.state_tensors`): module
parameters under "<module>.<name>", Adam's per-parameter state flattened as "<optimiser>.<i>.step|exp_avg|
exp_avg_sq", torch generator states as "rng.<name>" uint8 tensors. `check_and_load` validates every key,
shape, dtype and finite value before it changes anything, so a bad checkpoint is refused whole.
"""

from __future__ import annotations

import re
from typing import Any

import torch
from torch import Tensor, nn

ADAM_KEYS = ("step", "exp_avg", "exp_avg_sq")


def state_tensors(
    modules: dict[str, nn.Module],
    optimisers: dict[str, torch.optim.Optimizer],
    generators: dict[str, torch.Generator],
) -> dict[str, Tensor]:
    """Every tensor needed to continue bit-for-bit (copies)."""
    out: dict[str, Tensor] = {}
    for prefix, mod in modules.items():
        for k, v in mod.state_dict().items():
            out[f"{prefix}.{k}"] = v.detach().clone()
    for prefix, (opt, _) in optimisers.items():
        for idx, st in opt.state_dict()["state"].items():
            for k, v in st.items():
                out[f"{prefix}.{idx}.{k}"] = torch.as_tensor(v).clone()
    for name, gen in generators.items():
        out[f"rng.{name}"] = gen.get_state()
    return out


def check_and_load(
    tensors: dict[str, Tensor],
    modules: dict[str, nn.Module],
    optimisers: dict[str, tuple[torch.optim.Optimizer, list[Tensor]]],
    generators: dict[str, torch.Generator],
    after_checks: Any = None,
) -> None:
    """Load `state_tensors` output; ValueError naming the first problem, before anything is changed.

    `optimisers` maps a prefix to (optimiser, its parameters in order); an optimiser's state may be absent
    (no step taken yet). `after_checks()` runs once the tensors passed and before any copy: the caller's
    own validation of the JSON side, so that it too can refuse the checkpoint with nothing half-loaded.
    """
    mine = state_tensors(modules, {}, generators)
    for prefix, (_, params) in optimisers.items():
        if any(k.startswith(prefix + ".") for k in tensors):  # Adam state exists after the first step
            for idx, p in enumerate(params):
                mine[f"{prefix}.{idx}.step"] = torch.zeros((), dtype=torch.float32)
                mine[f"{prefix}.{idx}.exp_avg"] = p.detach()
                mine[f"{prefix}.{idx}.exp_avg_sq"] = p.detach()
    missing, extra = sorted(set(mine) - set(tensors)), sorted(set(tensors) - set(mine))
    if missing or extra:
        raise ValueError(f"checkpoint tensors: missing {missing[:5]}, unexpected {extra[:5]}")
    for k, v in mine.items():
        if tensors[k].shape != v.shape or tensors[k].dtype != v.dtype:
            raise ValueError(f"{k}: checkpoint has {tuple(tensors[k].shape)}/{tensors[k].dtype}, "
                             f"expected {tuple(v.shape)}/{v.dtype}")  # fmt: skip
        if v.is_floating_point() and not torch.isfinite(tensors[k]).all():
            raise ValueError(f"{k}: non-finite values in checkpoint")
    if after_checks is not None:
        after_checks()
    for prefix, mod in modules.items():
        mod.load_state_dict({k: tensors[f"{prefix}.{k}"] for k in mod.state_dict()})
    for prefix, (opt, params) in optimisers.items():
        state = {}
        if f"{prefix}.0.step" in tensors:
            for idx in range(len(params)):
                state[idx] = {k: tensors[f"{prefix}.{idx}.{k}"].clone() for k in ADAM_KEYS}
        opt.load_state_dict({"state": state, "param_groups": opt.state_dict()["param_groups"]})
    for name, gen in generators.items():
        gen.set_state(tensors[f"rng.{name}"].clone())


def resolve_device(name: str) -> torch.device:
    """A learner's torch device from its config string: "cpu", "cuda" or "cuda:N" (CPU is the default and what
    CI tests); ValueError naming the field for anything else, or for cuda where torch sees no such GPU."""
    if not isinstance(name, str) or not re.fullmatch(r"cpu|cuda(:\d+)?", name):
        raise ValueError(f"device: {name!r} must be 'cpu', 'cuda' or 'cuda:N'")
    dev = torch.device(name)
    if dev.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if (dev.index or 0) >= count:
            raise ValueError(f"device: {name!r} asked for, but torch sees {count} CUDA device(s)")
    return dev


def check_shapes(meta: dict[str, Any], obj: Any, what: str = "learner") -> None:
    """The team sizes and dimensions a checkpoint was written for must be this learner's."""
    for key in ("n_red", "n_blue", "obs_dim", "n_actions"):
        if meta.get(key) != getattr(obj, key):
            raise ValueError(f"{key}: checkpoint has {meta.get(key)!r}, this {what} {getattr(obj, key)!r}")


def counters_from(meta: dict[str, Any], keys: tuple[str, ...]) -> dict[str, int]:
    """Non-negative integer counters from a checkpoint's JSON; ValueError naming a bad one."""
    out = {}
    for key in keys:
        val = meta.get(key)
        if isinstance(val, bool) or not isinstance(val, int) or val < 0:
            raise ValueError(f"{key}: {val!r} is not a non-negative integer")
        out[key] = val
    return out
