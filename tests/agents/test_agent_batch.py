"""The batched agent's acting, pure: one call for N arenas against N single-agent calls (the oracle).

The agent node answers an ArenaStateBatch with `choose_actions` on the N observations of its UAV; here the
same function is called once per arena on (1, obs_dim) slices with a generator in the same state, and the
observations are checked against the one definition (`core.observation.local_observations`).
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys

import numpy as np
import pytest

from uav_duel_agents.agent_node import choose_actions, finish_observation
from uav_duel_agents.policy_file import NumpyActor
from uav_duel_sim.core.observation import local_observations, observation_index
from uav_duel_sim.core.params import TEAM_BLUE, TEAM_RED, ArenaParams
from uav_duel_sim.core.pilots import PILOTS
from uav_duel_sim.threads import THREAD_VARS, pin_env

N = 64


def actor(seed: int = 0) -> NumpyActor:
    rng = np.random.default_rng(seed)
    sizes = (14, 64, 64, 6)
    t = {}
    for layer, (i, o) in enumerate(itertools.pairwise(sizes)):
        t[f"fc{layer}.weight"] = rng.normal(0, 0.3, (o, i)).astype(np.float32)
        t[f"fc{layer}.bias"] = rng.normal(0, 0.1, o).astype(np.float32)
    return NumpyActor(t)


def observations(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """N arenas' packed states (N, A, 4) with unwrapped yaws, and every UAV's observation from the core."""
    pos = rng.uniform(-1, 1, (N, 6, 2))
    yaw = rng.uniform(-9, 9, (N, 6))
    speed = rng.uniform(0, 1, (N, 6))
    packed = np.concatenate([pos, yaw[..., None], speed[..., None]], axis=-1)
    return packed, local_observations(pos, yaw, speed, 3)


def test_batched_observation_is_the_one_definitions() -> None:
    packed, want = observations(np.random.default_rng(1))
    for i in range(6):
        out = np.zeros((N, 1, 14), np.float32)
        got = finish_observation(packed.copy(), observation_index(3, 3, 4)[i : i + 1], out)[:, 0]
        np.testing.assert_array_equal(got, want[:, i])


def oracle_agrees(
    batched: tuple[np.ndarray, np.ndarray | None], singles: list[tuple[np.ndarray, ...]]
) -> None:
    acts, logp = batched
    assert acts.shape == (N,)
    np.testing.assert_array_equal(acts, [int(a[0]) for a, _ in singles])
    if logp is None:
        assert all(lp is None for _, lp in singles)
    else:
        # One matmul of N rows against N of one row: BLAS may sum in another order, so a few ulps apart.
        np.testing.assert_allclose(logp, [float(lp[0]) for _, lp in singles], rtol=0, atol=2e-5)
        assert (logp <= 0).all()


@pytest.mark.parametrize("explore", [False, True])
def test_an_actor_on_n_arenas_acts_as_n_single_calls(explore: bool) -> None:
    _, obs = observations(np.random.default_rng(2))
    net = actor()
    for i in (0, 4):
        o = np.ascontiguousarray(obs[:, i])
        kw = {"explore": explore, "tau": 0.7, "log_probs": True}
        batched = choose_actions(o, net, None, np.random.default_rng(3), **kw)
        rng = np.random.default_rng(3)  # the same generator state: the same draws, row by row
        singles = [choose_actions(o[k : k + 1], net, None, rng, **kw) for k in range(N)]
        oracle_agrees(batched, singles)
        if explore:  # the log-probability is the behaviour policy's: log softmax(logits / tau)[a]
            z = (net.logits(o) / np.float32(0.7)).astype(np.float64)
            top = z.max(-1)
            want = z[np.arange(N), batched[0]] - top - np.log(np.exp(z - top[:, None]).sum(-1))
            np.testing.assert_allclose(batched[1], want, atol=2e-5)
            # and the sampled actions are `sample`'s (the same draws)
            np.testing.assert_array_equal(batched[0], net.sample(o, 0.7, np.random.default_rng(3)))


@pytest.mark.parametrize("pilot", sorted(PILOTS))
def test_a_pilot_on_n_arenas_acts_as_n_single_calls(pilot: str) -> None:
    _, obs = observations(np.random.default_rng(4))
    cooldown = np.random.default_rng(5).integers(0, 3, N)
    p = ArenaParams()
    for i, team in ((1, TEAM_RED), (5, TEAM_BLUE)):
        o = np.ascontiguousarray(obs[:, i])
        kw = {"params": p, "team": team, "log_probs": True}
        batched = choose_actions(o, None, PILOTS[pilot], np.random.default_rng(6), cooldown=cooldown, **kw)
        rng = np.random.default_rng(6)
        singles = [
            choose_actions(o[k : k + 1], None, PILOTS[pilot], rng, cooldown=cooldown[k : k + 1], **kw)
            for k in range(N)
        ]
        oracle_agrees(batched, singles)


def test_the_swarm_environment_pins_blas_threads_unless_the_user_set_them() -> None:
    env = pin_env({"OMP_NUM_THREADS": "4", "PATH": "/bin"})
    assert env == {
        "OMP_NUM_THREADS": "4",
        "PATH": "/bin",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
    }


@pytest.mark.parametrize(("given", "want"), [(None, 1), ("2", min(2, os.cpu_count() or 1))])
def test_the_node_guard_gives_one_blas_thread_before_numpy_loads(given: str | None, want: int) -> None:
    """`pinned_main` (the node executables' entry points) in a fresh interpreter without the variables."""
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given  # the user's setting wins
    code = (
        "import sys, uav_duel_sim.threads as t; "
        "sys.modules['probe'] = type(sys)('probe'); sys.modules['probe'].main = lambda: print(t.blas_threads()); "
        "t.pinned_main('probe')()"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.split()[-1]) == want
