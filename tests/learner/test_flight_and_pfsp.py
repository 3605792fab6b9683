"""Three rules with a number behind them, each tested so that its sabotage fails (issue 24): the PFSP weights
of the self-play pool, the flight a policy file asks for, and the choice of that flight."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from uav_duel_agents.policy_file import save_policy
from uav_duel_learner.evaluation import choose_flight
from uav_duel_learner.opponents import SelfPlayPool, file_policy, pilot_policy
from uav_duel_sim.core.params import Action, ArenaParams


def constant_actor(bias: list[float], hidden: int = 4, obs_dim: int = 14) -> dict[str, np.ndarray]:
    """An actor whose logits are `bias` whatever it sees (zero weights)."""
    return {
        "fc0.weight": np.zeros((hidden, obs_dim), np.float32),
        "fc0.bias": np.zeros(hidden, np.float32),
        "fc1.weight": np.zeros((len(bias), hidden), np.float32),
        "fc1.bias": np.asarray(bias, np.float32),
    }


def test_pfsp_weights_against_a_hand_computation() -> None:
    pool = SelfPlayPool(ArenaParams(), power=2.0, ema=0.1)
    tensors = [constant_actor([0.0] * 6)] * 3
    for name in ("a", "b", "c"):
        pool.add(name, tensors)
    pool.record("b", np.ones(10, bool))  # the learner beat b: win 0.9 * 0.5 + 0.1 * 1 = 0.55
    pool.record("c", np.zeros(10, bool))  # and lost to c: 0.45
    # (1 - w)^2 + 0.05: a 0.25 + 0.05 = 0.30, b 0.45^2 + 0.05 = 0.2525, c 0.55^2 + 0.05 = 0.3525; sum 0.905.
    np.testing.assert_allclose(pool.weights(), np.array([0.30, 0.2525, 0.3525]) / 0.905, rtol=1e-12)
    # The draw follows the weights: c, the member the learner beats least, is played most.
    rng = np.random.default_rng(0)
    names = [pool.draw(rng)[0] for _ in range(4000)]
    freq = np.array([names.count(n) for n in ("a", "b", "c")]) / len(names)
    np.testing.assert_allclose(freq, np.array([0.30, 0.2525, 0.3525]) / 0.905, atol=0.025)


BIAS = [0.0, 2.0, 0.0, 0.0, 0.0, 0.0]  # TURN_LEFT favoured: greedy always 1; sampled softmax(BIAS / tau)


def p_left(tau: float) -> float:
    return float(np.exp(2.0 / tau) / (np.exp(2.0 / tau) + 5.0))


def test_file_policy_flies_the_files_flight(tmp_path: Path) -> None:
    """A file that says "sample at tau 2" is flown sampled at tau 2 (the action distribution, not the
    parsed metadata): P(TURN_LEFT) = e / (e + 5) = 0.352, where greedy gives 1 and tau 1 gives 0.596."""
    actors = {f"adv{i}": constant_actor(BIAS) for i in (1, 2, 3)}
    sampled, plain = tmp_path / "sampled.safetensors", tmp_path / "plain.safetensors"
    save_policy(sampled, actors, {"flight": {"mode": "sample", "tau": 2.0}})
    save_policy(plain, actors, {})
    obs = np.zeros((4000, 3, 14), np.float32)
    rng = np.random.default_rng(1)
    for mirrored in (False, True):
        act = file_policy(sampled, mirrored=mirrored)(obs, rng, None)
        assert abs(np.mean(act == int(Action.TURN_LEFT)) - p_left(2.0)) < 0.03, mirrored
        assert len(np.unique(act)) == 6
    assert (file_policy(plain)(obs, rng, None) == int(Action.TURN_LEFT)).all()  # no flight: greedy
    assert (file_policy(sampled, greedy=True)(obs, rng, None) == int(Action.TURN_LEFT)).all()  # forced


@pytest.mark.parametrize("winner", ["greedy", "sample"])
def test_choose_flight_picks_the_flight_that_wins(winner: str) -> None:
    """One flight flies the scripted pursuit pilot (beats idle blue 1.00), the other holds (idle against idle:
    about even, 0.53 here). The choice must be the pursuit's flight, whichever it is."""
    pursuit, idle = pilot_policy("scripted"), pilot_policy("idle")

    def team(greedy: bool, tau: float):  # type: ignore[no-untyped-def]
        return pursuit if greedy == (winner == "greedy") else idle

    flight, res = choose_flight(team, pilot_policy("idle"), episodes=40, seed=0, tau=0.7)
    assert res[winner]["win"] > 0.9 and res["greedy" if winner == "sample" else "sample"]["win"] < 0.7
    assert flight == ({"mode": "greedy"} if winner == "greedy" else {"mode": "sample", "tau": 0.7})
