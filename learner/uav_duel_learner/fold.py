"""The fold maths between MAPPO's actor and the policy file's plain ReLU MLP (pure numpy).

MAPPO's actor applies a fixed linear input map M (`input_map`) and, when team-shared, reads a one-hot agent
id; both are linear in the input, so they fold into the exported fc0 (`fold_actor`), and `unfold_actors`
gives back MAPPO's stacked tensors from a team's exported actors (docs/learner.md). One module that
mappo.py and export.py both import, so neither imports the other.
"""

from __future__ import annotations

import numpy as np


def input_map(n_team: int, n_opp: int, relative: bool) -> np.ndarray:
    """The fixed linear map M (O, O) the actor applies to its observation first: f = M o.

    relative=True replaces every other UAV's (x, y) by its position relative to the observer (x_k - x_self,
    y_k - y_self) and keeps the rest; the actor no longer has to learn the subtraction. Being linear, M folds
    into the exported fc0 (W0 M), so the agents' forward pass is unchanged.
    """
    o = 2 * (n_team + n_opp) + 2
    m = np.eye(o, dtype=np.float32)
    if relative:
        for k in range(1, n_team + n_opp):
            m[2 * k, 0] = -1.0
            m[2 * k + 1, 1] = -1.0
    return m


def fold_actor(
    weights: list[np.ndarray],
    biases: list[np.ndarray],
    model: int,
    in_map: np.ndarray,
    agent: int | None,
) -> dict[str, np.ndarray]:
    """One UAV's actor as a plain ReLU MLP on its raw observation, from stacked (BatchedMLP) tensors.

    weights[l] (M, in, out), biases[l] (M, 1, out). The first layer's input is [M_in o; one-hot id] when
    `agent` is given (a team-shared actor), else M_in o; both fold into fc0: W0 [M o; e_i] + b0 =
    (W0_obs M) o + (b0 + W0_id[:, i]). Computed in float64, stored float32.
    """
    obs_dim = in_map.shape[1]
    out: dict[str, np.ndarray] = {}
    for layer, (w, b) in enumerate(zip(weights, biases, strict=True)):
        wt = np.asarray(w[model], np.float64).T  # (out, in)
        bias = np.asarray(b[model, 0], np.float64)
        if layer == 0:
            if agent is not None:
                bias = bias + wt[:, obs_dim + agent]
            wt = wt[:, :obs_dim] @ np.asarray(in_map, np.float64)
        out[f"fc{layer}.weight"] = np.ascontiguousarray(wt, dtype=np.float32)
        out[f"fc{layer}.bias"] = np.ascontiguousarray(bias, dtype=np.float32)
    return out


def unfold_actors(
    actors: list[dict[str, np.ndarray]], in_map: np.ndarray, shared: bool
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The inverse of `fold_actor` for a whole team: stacked BatchedMLP weights (M, in, out) and biases
    (M, 1, out) whose fold gives back each UAV's exported actor (up to float32 rounding).

    `shared` (one team-shared actor with a one-hot id, M = 1): every layer but fc0's bias must be the same
    for all UAVs (else ValueError); fc0's bias is their mean and the id columns carry the rest. Otherwise
    M = len(actors). fc0's observation columns are W_folded M^-1 (M, the actor's fixed input map, is
    invertible)."""
    inv = np.linalg.inv(np.asarray(in_map, np.float64))
    n_layers = len(actors[0]) // 2
    ws: list[np.ndarray] = []
    bs: list[np.ndarray] = []
    for layer in range(n_layers):
        w = [np.asarray(a[f"fc{layer}.weight"], np.float64) for a in actors]  # (out, in) each
        b = [np.asarray(a[f"fc{layer}.bias"], np.float64) for a in actors]
        if layer == 0:
            w = [wi @ inv for wi in w]
        if not shared:
            ws.append(np.stack([wi.T for wi in w]).astype(np.float32))
            bs.append(np.stack([bi[None, :] for bi in b]).astype(np.float32))
            continue
        if any(not np.allclose(wi, w[0], atol=1e-5) for wi in w) or (
            layer > 0 and any(not np.allclose(bi, b[0], atol=1e-6) for bi in b)
        ):
            raise ValueError(f"fc{layer}: the UAVs' actors differ: not one team-shared actor")
        wt = w[0].T  # (in, out)
        b0 = np.mean(b, axis=0)
        if layer == 0:
            ids = np.stack([bi - b0 for bi in b])  # (n, out): W0_id[:, i] = b_i - b0
            wt = np.concatenate([wt, ids], axis=0)
        ws.append(wt[None].astype(np.float32))
        bs.append(b0[None, None, :].astype(np.float32))
    return ws, bs
