"""The attention core of the CM-MADDPG critic alone, forward + backward, in the ways tried (docs/learner.md).

    python benchmarks/bench_attention_core.py [--reps 30] [--compile]

Shape of one update's online critic: 2 twins x 1024 samples = 2,048 sets of 3 red queries against 6 tokens
of 32 (the scores, the softmax, the weighted sum). Prints the median ms of each formulation: batched
`bmm` (what networks.AttentionCritic uses), a broadcast multiply-sum, a loop over the keys, a batch-last
layout, and with --compile `torch.compile` of the bmm form (its compile time too). Also the GEMM rates
the update's floor rests on: one 1024^3 matmul and one head-layer shape, (6144 x 64) @ (64 x 64).
One thread, as the learner runs.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import torch
from torch import Tensor

N, R, A, D = 2048, 3, 6, 32


def softmax(s: Tensor, dim: int = -1) -> Tensor:
    e = torch.exp(s - s.detach().amax(dim, keepdim=True))  # the explicit form networks.py uses
    return e / e.sum(dim, keepdim=True)


def by_bmm(u: Tensor, z: Tensor) -> Tensor:
    return torch.bmm(softmax(torch.bmm(u, z.transpose(1, 2))), z)


def by_broadcast(u: Tensor, z: Tensor) -> Tensor:
    a = softmax((u.unsqueeze(2) * z.unsqueeze(1)).sum(-1))
    return (a.unsqueeze(-1) * z.unsqueeze(1)).sum(2)


def by_key_loop(u: Tensor, z: Tensor) -> Tensor:
    a = softmax(torch.stack([(u * z[:, j : j + 1]).sum(-1) for j in range(A)], -1))
    out = a[..., 0:1] * z[:, 0:1]
    for j in range(1, A):
        out = out + a[..., j : j + 1] * z[:, j : j + 1]
    return out


def by_batch_last(u: Tensor, z: Tensor) -> Tensor:
    ut, zt = u.permute(1, 2, 0), z.permute(1, 2, 0)  # (R, D, N), (A, D, N)
    a = softmax((ut.unsqueeze(1) * zt.unsqueeze(0)).sum(2), dim=1)  # (R, A, N)
    return (a.unsqueeze(2) * zt.unsqueeze(0)).sum(1).permute(2, 0, 1)


def median_ms(fn: Callable[[], object], reps: int) -> float:
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return sorted(ts)[len(ts) // 2] * 1e3


def gflops(m: int, k: int, n: int, reps: int) -> float:
    a, b = torch.randn(m, k), torch.randn(k, n)
    for _ in range(3):
        a @ b
    return 2 * m * k * n / (median_ms(lambda: a @ b, reps) / 1e3) / 1e9


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=30)
    ap.add_argument("--compile", action="store_true", help="also torch.compile the bmm form (slow to build)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    u = torch.randn(N, R, D, requires_grad=True)
    z = torch.randn(N, A, D, requires_grad=True)
    grad = torch.randn(N, R, D)
    forms: dict[str, Callable[[Tensor, Tensor], Tensor]] = {
        "bmm": by_bmm, "broadcast": by_broadcast, "key loop": by_key_loop, "batch-last": by_batch_last,
    }  # fmt: skip
    if args.compile:
        forms["torch.compile(bmm)"] = torch.compile(by_bmm)
    ref = by_bmm(u, z).detach()
    for name, f in forms.items():
        t0 = time.perf_counter()
        out = f(u, z)
        torch.testing.assert_close(out.detach(), ref, rtol=1e-4, atol=1e-5)  # the same function
        out.backward(grad)
        warm = time.perf_counter() - t0
        ms = median_ms(lambda f=f: f(u, z).backward(grad), args.reps)
        print(f"{name:<20} forward+backward median {ms:6.2f} ms  (first call {warm:.1f} s)")
    print(f"1024^3 matmul: {gflops(1024, 1024, 1024, 20):.1f} GFLOP/s; "
          f"(6144 x 64) @ (64 x 64): {gflops(6144, 64, 64, 50):.1f} GFLOP/s")  # fmt: skip


if __name__ == "__main__":
    main()
