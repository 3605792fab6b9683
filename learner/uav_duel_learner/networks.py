"""Networks of the learners, batched over agents (and twin critics) so an update is a few large ops.

Why batched: at batch 1024 the arithmetic of one CM-MADDPG update is a few ms, but a per-agent Python loop
over 3 agents x 2 twin attention critics issues hundreds of small torch ops whose fixed overhead dominates
(~49 ms measured). Here every parameter carries a leading "model" dimension (agents, or twin x agent for
critics) and one `torch.baddbmm` evaluates all models at once.

Layouts (M = number of stacked models, B = batch):
- `ActorBank`: M = n_red actors; weight (M, in, out) so that x (M, B, in) @ W -> (M, B, out). The exported
  per-agent tensors follow the agents' naming contract `fc{l}.weight` (out, in), `fc{l}.bias` (out,).
- `MLPCritic` / `AttentionCritic`: M = n_twin * n_red, model index c = twin * n_red + agent. Both take the
  observations of ALL UAVs (B, A, O) and the one-hot actions of the red UAVs (B, n_red, n_actions) or, for
  the actor loss, one joint action per model (M', B, n_red, n_actions). Blue actions are not inputs: blue is
  the environment's (random or frozen) opponent, its action is part of the transition noise.

Both critics have the same interface: `forward(obs, act)` -> Q (n_twin*n_red, B) for the critic loss and
`forward_policy(obs, act, act_pi, params)` -> Q^1 (n_red, B) for the actor loss, where agent i's buffer
action is replaced by its policy action; `params` (detached weights) keeps the actor loss out of the critic.

Backward: a `BatchedMLP` is one autograd node with the hand-written `mlp_backward` (`_HandMLP`), and the
critic's attention step is `_Attend`; `plain_autograd(...)` records every op instead (the tests' oracle).
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections.abc import Iterator
from typing import Any

import torch
from torch import Tensor, nn

_ACT = {
    "relu": torch.relu_,  # only ever applied to a fresh matmul output (safe in place for autograd)
    "leaky_relu": lambda x: torch.nn.functional.leaky_relu_(x, 0.01),
    "sigmoid": torch.sigmoid,
    "tanh": torch.tanh,
}


def _rows(t: Tensor, s: slice) -> Tensor:
    """t[s] along the model dim, or t itself where s takes every row: a full slice is still an autograd
    node whose backward allocates and fills a parameter-sized gradient (~20 us each, ~24 per update)."""
    return t if s.indices(t.shape[0]) == (0, t.shape[0], 1) else t[s]


def _uniform(shape: tuple[int, ...], fan_in: int, gen: torch.Generator | None) -> nn.Parameter:
    """nn.Linear's default init (U(-1/sqrt(fan_in), 1/sqrt(fan_in))), drawn from an explicit generator."""
    t = torch.empty(shape)
    bound = 1.0 / math.sqrt(fan_in)
    nn.init.uniform_(t, -bound, bound, generator=gen)
    return nn.Parameter(t)


class BatchedMLP(nn.Module):
    """M independent MLPs of the same shape: x (M, B, in) -> (M, B, out), ReLU between layers."""

    def __init__(self, n_models: int, sizes: tuple[int, ...], gen: torch.Generator | None = None) -> None:
        super().__init__()
        self.n_models = n_models
        self.sizes = tuple(sizes)
        self.hand_backward = True  # False: plain autograd (`plain_autograd`, the oracle of the tests)
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fin, fout in itertools.pairwise(sizes):
            self.weights.append(_uniform((n_models, fin, fout), fin, gen))
            self.biases.append(_uniform((n_models, 1, fout), fin, gen))

    def forward(self, x: Tensor, models: slice = slice(None), params: list[Tensor] | None = None) -> Tensor:
        """x (M', B, in) or (B, in) shared by all models -> (M', B, out) for the models `models`.

        With `hand_backward` (the default) the layers run as one autograd node whose backward is
        `mlp_backward` (`_HandMLP`); without it, autograd records each baddbmm/ReLU (the plain oracle)."""
        ws, bs = self._params(params)
        ws, bs = [_rows(w, models) for w in ws], [_rows(b, models) for b in bs]
        if x.dim() == 2:  # shared input for all models: (B, in)
            x = x.expand(ws[0].shape[0], *x.shape)
        if self.hand_backward:
            return _HandMLP.apply(x, *ws, *bs)
        n = len(ws)
        for layer, (w, b) in enumerate(zip(ws, bs, strict=True)):
            x = torch.baddbmm(b, x, w)
            if layer < n - 1:
                x = x.relu_()  # in place on the fresh matmul output: one less (M, B, h) buffer
        return x

    def _params(self, params: list[Tensor] | None) -> tuple[list[Tensor], list[Tensor]]:
        if params is None:
            return list(self.weights), list(self.biases)
        n = len(self.weights)
        return params[:n], params[n : 2 * n]

    def ordered_params(self) -> list[Tensor]:
        """Parameters in the order `forward(params=...)` expects."""
        return [*self.weights, *self.biases]


# Below this many outputs a layer's matmuls run transposed (C^T = B^T A^T): this BLAS is several times slower
# on a (2400 x 128) @ (128 x 6) product than on its transpose (6 x 128) @ (128 x 2400), and ~10x on the
# weight gradient (128 x 2400) @ (2400 x 6) (`benchmarks/bench_learn_flops.py --shapes` prints both
# orientations of every matmul of the update); the same arithmetic, so equal to float tolerance.
NARROW = 16


def mlp_forward_train(ws: list[Tensor], bs: list[Tensor], x: Tensor) -> list[Tensor]:
    """`BatchedMLP.forward` without autograd, keeping what `mlp_backward` needs: [x, h_1, ..., out].

    ws[l] (M, in, out), bs[l] (M, 1, out) (plain tensors, e.g. views of a flat buffer), x (M, B, in). The
    same baddbmm and in-place ReLU as `forward`, a narrow last layer computed transposed (`NARROW`); the
    output may be a transposed view.
    """
    acts = [x]
    n = len(ws)
    for layer, (w, b) in enumerate(zip(ws, bs, strict=True)):
        if w.shape[2] < NARROW:
            x = torch.baddbmm(b.transpose(1, 2), w.transpose(1, 2), x.transpose(1, 2)).transpose(1, 2)
        else:
            x = torch.baddbmm(b, x, w)
        if layer < n - 1:
            x = x.relu_()
        acts.append(x)
    return acts


def mlp_backward(
    ws: list[Tensor],
    acts: list[Tensor],
    dout: Tensor,
    gws: list[Tensor] | None,
    gbs: list[Tensor] | None,
    input_grad: bool = False,
) -> Tensor | None:
    """The hand-written backward of `mlp_forward_train`: dL/dW and dL/db written into gws / gbs (same
    shapes as ws / bs; None: not wanted) from dout = dL/d out (M, B, out). Returns dL/dx (M, B, in) if
    `input_grad`, else None.

    Per layer (row-vector convention, h = relu(x W + b)): dW = x^T g, db = sum_B g, and g_x = (g W^T) * [x > 0]
    for the layer below (x is the ReLU output of the layer below: zero where it was inactive). These are the
    matmuls autograd issues for baddbmm/relu, without the graph's per-op bookkeeping, and dW of a narrow
    layer transposed (`NARROW`).
    """
    g = dout
    for layer in range(len(ws) - 1, -1, -1):
        x = acts[layer]
        if gws is not None and gbs is not None:
            if ws[layer].shape[2] < NARROW:
                gws[layer].copy_(torch.bmm(g.transpose(1, 2), x).transpose(1, 2))
            else:
                torch.bmm(x.transpose(1, 2), g, out=gws[layer])
            torch.sum(g, dim=1, keepdim=True, out=gbs[layer])
        if layer or input_grad:
            gx = _input_grad(g, ws[layer])
            if not layer:
                return gx
            # ReLU's backward as autograd computes it (g where x > 0, else 0); g.masked_fill_(x <= 0, 0)
            # measured ~50x slower on (2400 x 128) here (its boolean mask is a separate, slow pass)
            g = torch.ops.aten.threshold_backward(gx, x, 0.0)
    return None


def _input_grad(g: Tensor, w: Tensor) -> Tensor:
    """g W^T for g (M, B, out), w (M, in, out): contiguous (M, B, in). With out == 1 it is a broadcast
    product (bmm with an inner dim of 1 measured ~8x slower here); from out = 6 on, bmm is ~15x faster
    than summing the out products."""
    if w.shape[2] != 1:
        return torch.bmm(g, w.transpose(1, 2))
    # into a contiguous buffer: g may arrive with any strides (a mean's backward expands), and the product
    # would inherit its layout, which the ReLU backward below then reads ~10x slower
    return torch.mul(g, w.transpose(1, 2), out=g.new_empty(g.shape[0], g.shape[1], w.shape[1]))


class _HandMLP(torch.autograd.Function):
    """`BatchedMLP`'s layers as one autograd node: forward `mlp_forward_train`, backward `mlp_backward`.
    apply(x, *ws, *bs) with sliced (M', ...) weights; weight gradients only where they are wanted (the
    actor loss passes detached critic weights), the input's only if x requires it."""

    @staticmethod
    def forward(ctx: Any, x: Tensor, *params: Tensor) -> Tensor:
        n = len(params) // 2
        ws, bs = list(params[:n]), list(params[n:])
        acts = mlp_forward_train(ws, bs, x)
        ctx.ws, ctx.acts = ws, acts
        # a narrow layer's output is a transposed view: what reads it (argmax, softmax over the last dim)
        # runs several times slower on it than on this small copy
        return acts[-1].contiguous()

    @staticmethod
    def backward(ctx: Any, dout: Tensor) -> tuple[Tensor | None, ...]:
        ws, acts = ctx.ws, ctx.acts
        n = len(ws)
        want = any(ctx.needs_input_grad[1:])
        gws = [torch.empty_like(w) for w in ws] if want else None
        gbs = [torch.empty(w.shape[0], 1, w.shape[2], dtype=w.dtype) for w in ws] if want else None
        gx = mlp_backward(ws, acts, dout, gws, gbs, input_grad=ctx.needs_input_grad[0])
        ctx.ws = ctx.acts = None
        return (gx, *(gws if want else [None] * n), *(gbs if want else [None] * n))


def _softmax(s: Tensor) -> Tensor:
    # explicit form: torch.softmax over a last dim of 6 was ~10x slower here than these four ops
    e = torch.exp(s - s.detach().amax(-1, keepdim=True))
    return e / e.sum(-1, keepdim=True)


class _Attend(torch.autograd.Function):
    """zeta = softmax(u z^T) z for u (N, R, d), z (N, A, d); returns (zeta, alpha), alpha not differentiable.

    Autograd's backward of the two bmms has two products with an inner dimension of R = 3 (both parts of
    dL/dz), which this BLAS runs ~5x slower than their FLOPs; here they are one bmm with inner dim 2R:
    dz = [alpha; ds]^T [dzeta; u]."""

    @staticmethod
    def forward(ctx: Any, u: Tensor, z: Tensor) -> tuple[Tensor, Tensor]:
        alpha = _softmax(torch.bmm(u, z.transpose(1, 2)))
        ctx.save_for_backward(u, z, alpha)
        ctx.mark_non_differentiable(alpha)
        return torch.bmm(alpha, z), alpha

    @staticmethod
    def backward(ctx: Any, dzeta: Tensor, _dalpha: Tensor | None) -> tuple[Tensor | None, Tensor | None]:
        u, z, alpha = ctx.saved_tensors
        dalpha = torch.bmm(dzeta, z.transpose(1, 2))  # (N, R, A)
        ds = alpha * (dalpha - (alpha * dalpha).sum(-1, keepdim=True))  # softmax's backward
        du = torch.bmm(ds, z) if ctx.needs_input_grad[0] else None
        dz = None
        if ctx.needs_input_grad[1]:
            dz = torch.bmm(torch.cat([alpha, ds], 1).transpose(1, 2), torch.cat([dzeta, u], 1))
        return du, dz


@contextlib.contextmanager
def plain_autograd(*modules: nn.Module) -> Iterator[None]:
    """Within: every `BatchedMLP` and `AttentionCritic` in `modules` records its ops for autograd (the
    plain oracle of the hand-written backwards)."""
    fast = [m for mod in modules for m in mod.modules() if isinstance(m, BatchedMLP | AttentionCritic)]
    for m in fast:
        m.hand_backward = False
    try:
        yield
    finally:
        for m in fast:
            m.hand_backward = True


class ActorBank(nn.Module):
    """The decentralised actors of all red agents: local observation -> action logits, one MLP per agent."""

    def __init__(
        self,
        n_agents: int,
        obs_dim: int,
        n_actions: int,
        hidden: tuple[int, ...],
        gen: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        self.n_agents, self.obs_dim, self.n_actions = n_agents, obs_dim, n_actions
        self.sizes = (obs_dim, *hidden, n_actions)
        self.mlp = BatchedMLP(n_agents, self.sizes, gen)

    def forward(self, obs: Tensor) -> Tensor:
        """obs (n_agents, B, obs_dim) -> logits (n_agents, B, n_actions)."""
        return self.mlp(obs)

    def export_agent(self, i: int) -> dict[str, Tensor]:
        """Agent i's tensors under the agents' naming contract (`fc{l}.weight` is (out, in))."""
        out: dict[str, Tensor] = {}
        for layer, (w, b) in enumerate(zip(self.mlp.weights, self.mlp.biases, strict=True)):
            out[f"fc{layer}.weight"] = w[i].detach().t().contiguous()
            out[f"fc{layer}.bias"] = b[i, 0].detach().clone()
        return out

    @torch.no_grad()
    def load_agent(self, i: int, tensors: dict[str, Tensor]) -> None:
        """Set agent i from contract-named tensors; names and shapes must match exactly."""
        n_layers = len(self.mlp.weights)
        expected = {f"fc{l}.{k}" for l in range(n_layers) for k in ("weight", "bias")}  # noqa: E741
        if set(tensors) != expected:
            raise ValueError(f"actor tensors: expected names {sorted(expected)}, got {sorted(tensors)}")
        for layer, (w, b) in enumerate(zip(self.mlp.weights, self.mlp.biases, strict=True)):
            tw, tb = tensors[f"fc{layer}.weight"], tensors[f"fc{layer}.bias"]
            if tuple(tw.shape) != (w.shape[2], w.shape[1]) or tuple(tb.shape) != (b.shape[2],):
                raise ValueError(
                    f"actor tensors: fc{layer} has shapes {tuple(tw.shape)}/{tuple(tb.shape)}, "
                    f"expected {(w.shape[2], w.shape[1])}/{(b.shape[2],)}"
                )
            if not (torch.isfinite(tw).all() and torch.isfinite(tb).all()):
                raise ValueError(f"actor tensors: fc{layer} has non-finite values")
            w[i].copy_(tw.t())
            b[i, 0].copy_(tb)


class MLPCritic(nn.Module):
    """MADDPG's centralised critic: Q_c([o_1..o_A; a_1..a_R]) for every model c = twin * n_red + i."""

    def __init__(
        self,
        n_twin: int,
        n_agents: int,
        n_red: int,
        obs_dim: int,
        n_actions: int,
        hidden: tuple[int, ...],
        gen: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        self.n_twin, self.n_red = n_twin, n_red
        self.n_models = n_twin * n_red
        self.clip_groups = self.n_models  # independent networks, one per (twin, agent)
        self.in_dim = n_agents * obs_dim + n_red * n_actions
        self.mlp = BatchedMLP(self.n_models, (self.in_dim, *hidden, 1), gen)

    def ordered_params(self) -> list[Tensor]:
        return self.mlp.ordered_params()

    def forward(
        self,
        obs: Tensor,
        act: Tensor,
        twins: slice = slice(None),
        params: list[Tensor] | None = None,
        cache: dict[str, Tensor] | None = None,
    ) -> Tensor:
        """obs (B, A, O), act (B, R, n_act) -> Q (T'*R, B), row twin*R + i (`cache` unused)."""
        b, r = obs.shape[0], self.n_red
        x = torch.cat([obs.reshape(b, -1), act.reshape(b, -1)], dim=1)  # (B, in): shared by all models
        start = 0 if twins.start is None else twins.start * r
        stop = self.n_models if twins.stop is None else twins.stop * r
        return self.mlp(x, slice(start, stop), params).squeeze(-1)

    def forward_policy(
        self,
        obs: Tensor,
        act: Tensor,
        act_pi: Tensor,
        params: list[Tensor] | None = None,
        cache: dict[str, Tensor] | None = None,
    ) -> Tensor:
        """Q^1_i(o, a_1..a~_i..a_R) for every red i (act (B, R, nA) buffer, act_pi (R, B, nA)) -> (R, B).
        `cache` is accepted for interface parity with AttentionCritic and unused."""
        b, r = obs.shape[0], self.n_red
        eye = torch.eye(r, dtype=act.dtype).view(r, 1, r, 1)
        joint = act.unsqueeze(0) * (1.0 - eye) + act_pi.unsqueeze(2) * eye  # (R, B, R, nA)
        o = obs.reshape(1, b, -1).expand(r, b, obs.shape[1] * obs.shape[2])
        x = torch.cat([o, joint.reshape(r, b, -1)], dim=2)
        return self.mlp(x, slice(0, r), params).squeeze(-1)


class AttentionCritic(nn.Module):
    """The attention critic of section 2.2.1; one network per twin evaluates the Q of every red agent.

    As printed in the paper, W_o, W_a, W_q, W_k, W_v carry no agent index, so they are shared by all agents
    and all Q_i of one twin come from one pass:
        z_j = sigma(W_o o_j + W_a a_j + b) for red UAVs j (one matmul on [o_j; onehot(a_j)]),
        z_j = sigma(W_o^B o_j + b^B)       for blue UAVs (no action input, see the module docstring),
        q_i = W_q z_i, k_j = W_k z_j, v_j = W_v z_j over all UAVs j (teammates, opponents and i itself),
        alpha_ij = softmax_j(q_i . k_j / sqrt(d)),  c_i = sum_j alpha_ij v_j,
        Q_i = f_i([z_i; c_i])  (a ReLU MLP head per red agent i and twin: the agents' rewards differ).
    Stacked dims: embeddings/attention (n_twin, ...), heads (n_twin * n_red, ...) with c = twin*n_red + i.

    Computed in an equivalent order that never projects the A tokens: q_i . k_j = (z_i W_q W_k^T) . z_j and
    sum_j alpha_ij W_v z_j = W_v sum_j alpha_ij z_j (row-vector convention). Memory traffic, not FLOPs, is
    what an update costs on a small shared CPU, and this drops the two (B, A, d) projections and their
    gradients. For the actor loss (`forward_policy`), Q_i is re-evaluated with only agent i's token
    re-embedded from its policy action: the other tokens do not depend on a_i and are reused.
    """

    def __init__(
        self,
        n_twin: int,
        n_agents: int,
        n_red: int,
        obs_dim: int,
        n_actions: int,
        dim: int,
        head_hidden: tuple[int, ...],
        activation: str = "relu",
        gen: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        self.n_twin, self.n_agents, self.n_red, self.dim = n_twin, n_agents, n_red, dim
        self.n_models = n_twin * n_red
        self.clip_groups = n_twin  # one network per twin (shared attention + its agents' heads)
        self.n_blue = n_agents - n_red
        self.act = _ACT[activation]
        fin_r = obs_dim + n_actions
        self.w_red = _uniform((n_twin, fin_r, dim), fin_r, gen)
        self.b_red = _uniform((n_twin, 1, dim), fin_r, gen)
        self.w_blue = _uniform((n_twin, obs_dim, dim), obs_dim, gen)
        self.b_blue = _uniform((n_twin, 1, dim), obs_dim, gen)
        self.w_q = _uniform((n_twin, dim, dim), dim, gen)
        self.w_k = _uniform((n_twin, dim, dim), dim, gen)
        self.w_v = _uniform((n_twin, dim, dim), dim, gen)
        self.head = BatchedMLP(self.n_models, (2 * dim, *head_hidden, 1), gen)
        self.scale = 1.0 / math.sqrt(dim)
        self.hand_backward = True  # the attention step as `_Attend` (False: plain autograd, the oracle)

    def ordered_params(self) -> list[Tensor]:
        return [
            self.w_red, self.b_red, self.w_blue, self.b_blue, self.w_q, self.w_k, self.w_v,
            *self.head.ordered_params(),
        ]  # fmt: skip

    def _unpack(self, params: list[Tensor] | None, twins: slice) -> tuple[list[Tensor], list[Tensor] | None]:
        ps = params if params is not None else self.ordered_params()
        att = [_rows(p, twins) for p in ps[:7]]
        return att, (ps[7:] if params is not None else None)

    def _embed(self, att: list[Tensor], obs: Tensor, act: Tensor) -> tuple[Tensor, Tensor]:
        """Red tokens (T, B*R, d) and all tokens (T*B, A, d) from obs (B, A, O), act (B, R, nA)."""
        w_red, b_red, w_blue, b_blue = att[:4]
        t, b, r, nb, d = w_red.shape[0], obs.shape[0], self.n_red, self.n_blue, self.dim
        x_red = torch.cat([obs[:, :r], act], dim=2).reshape(b * r, -1)
        z_red = self.act(torch.baddbmm(b_red, x_red.expand(t, b * r, x_red.shape[1]), w_red))
        x_blue = obs[:, r:].reshape(b * nb, -1)
        z_blue = self.act(torch.baddbmm(b_blue, x_blue.expand(t, b * nb, x_blue.shape[1]), w_blue))
        z = torch.cat([z_red.view(t, b, r, d), z_blue.view(t, b, nb, d)], dim=2).view(t * b, r + nb, d)
        return z_red, z

    def _heads(
        self, z_i: Tensor, zeta: Tensor, w_v: Tensor, models: slice, head: list[Tensor] | None
    ) -> Tensor:
        """Q (T*R, B) of the per-(twin, agent) heads f([z_i; c_i]), c_i = zeta_i W_v, from z_i and zeta
        (T, B, R, d) and W_v (T, d, d). W_v is folded into the c rows of each head's first layer
        ([z; zeta W_v] W1 = [z; zeta] [W1_z; W_v W1_c]): c is never formed, nor its gradient (what costs
        here is each pass over a (T, B, R, d) tensor, not the tiny (d, d) x (d, h) product)."""
        t, b, r, d = z_i.shape
        h = torch.cat([z_i.transpose(1, 2), zeta.transpose(1, 2)], dim=3).view(t * r, b, 2 * d)
        ws = [_rows(w, models) for w in (head if head is not None else self.head.ordered_params())]
        ws[0] = torch.cat([ws[0][:, :d], torch.bmm(w_v.repeat_interleave(r, 0), ws[0][:, d:])], 1)
        return self.head(h, slice(None), ws).squeeze(-1)

    def forward(
        self,
        obs: Tensor,
        act: Tensor,
        twins: slice = slice(None),
        params: list[Tensor] | None = None,
        return_alpha: bool = False,
        cache: dict[str, Tensor] | None = None,
    ) -> Tensor | tuple[Tensor, Tensor]:
        """obs (B, A, O), act (B, R, n_act) -> Q (T'*R, B), row twin*R + i; optionally alpha (T', B, R, A).

        `cache` (a dict) receives the tokens "z" (T'*B, A, d), which `forward_policy` can reuse."""
        att, head = self._unpack(params, twins)
        w_q, w_k, w_v = att[4], att[5], att[6]
        t, b, r, a, d = w_q.shape[0], obs.shape[0], self.n_red, self.n_agents, self.dim
        z_red, z = self._embed(att, obs, act)
        if cache is not None:
            cache["z"] = z
        qk = torch.bmm(w_q, w_k.transpose(1, 2)) * self.scale  # (T, d, d)
        u = torch.bmm(z_red, qk).view(t * b, r, d)  # q_i W_k^T / sqrt(d)
        if self.hand_backward:
            zeta, alpha = _Attend.apply(u, z)
        else:
            alpha = _softmax(torch.bmm(u, z.transpose(1, 2)))  # (T*B, R, A)
            zeta = torch.bmm(alpha, z)  # sum_j alpha_ij z_j
        start = 0 if twins.start is None else twins.start * r
        stop = self.n_models if twins.stop is None else twins.stop * r
        q_val = self._heads(z_red.view(t, b, r, d), zeta.view(t, b, r, d), w_v, slice(start, stop), head)
        return (q_val, alpha.view(t, b, r, a)) if return_alpha else q_val

    def forward_policy(
        self,
        obs: Tensor,
        act: Tensor,
        act_pi: Tensor,
        params: list[Tensor] | None = None,
        cache: dict[str, Tensor] | None = None,
    ) -> Tensor:
        """Q^1_i(o, a_1..a~_i..a_R) for every red i: act (B, R, nA) from the buffer, act_pi (R, B, nA) the
        policies' (differentiable) actions. Returns (R, B). Uses the first twin only. `cache` from a
        `forward` on the same obs/act with the same weights saves re-embedding the buffer tokens."""
        att, head = self._unpack(params, slice(0, 1))
        w_red, b_red, w_q, w_k, w_v = att[0], att[1], att[4], att[5], att[6]
        b, r, a, d = obs.shape[0], self.n_red, self.n_agents, self.dim
        if cache is not None and "z" in cache:
            z = cache["z"][:b].detach()  # twin 0's tokens: no gradient to the actors through them
        else:
            with torch.no_grad():
                _, z = self._embed(att, obs, act)  # (B, A, d)
        x_pi = torch.cat([obs[:, :r], act_pi.transpose(0, 1)], dim=2).reshape(b * r, -1)
        z_pi = self.act(torch.addmm(b_red[0], x_pi, w_red[0]))  # (B*R, d): agent i with its a~_i
        qk = (w_q[0] @ w_k[0].t()) * self.scale
        u = (z_pi @ qk).view(b, r, d)
        z_pi = z_pi.view(b, r, d)
        # agent i attends to the buffer tokens with its own slot j = i replaced by its policy token
        eye = torch.eye(r, a, dtype=z.dtype)
        s = torch.bmm(u, z.transpose(1, 2)) * (1.0 - eye) + ((u * z_pi).sum(-1, keepdim=True) * eye)
        alpha = _softmax(s)  # (B, R, A)
        zeta = (
            torch.bmm(alpha * (1.0 - eye), z) + alpha[:, :, :r].diagonal(dim1=1, dim2=2).unsqueeze(-1) * z_pi
        )
        return self._heads(z_pi.unsqueeze(0), zeta.view(1, b, r, d), w_v, slice(0, r), head)
