"""The real learner's weights and exploration reach real agents, signature-checked (the cross-package contract).

`ros2 run uav_duel_learner learner` with this run's keyring publishes version 1 of every red actor at start
(latched) and its exploration temperature, signed; an agent holding this run's keyring flies them, one
holding another run's keyring rejects them as bad_signature and keeps sending HOLD with version 0.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from agent_harness import Probe

from support.ros_procs import RosProcesses, ros_context
from uav_duel_sim import auth

pytestmark = pytest.mark.ros


def test_learner_weights_fly_with_this_runs_keyring_and_are_refused_in_another_run(
    ros: RosProcesses, tmp_path: Path
) -> None:
    def needs(uav: str) -> dict[str, auth.KeyNeeds]:
        return {
            "learner": auth.KeyNeeds(sign=True),
            uav: auth.KeyNeeds([auth.action_label("", uav)], verify=True),
        }

    run, other = (
        auth.make_run_keys(tmp_path / "run", needs("adv1")),
        auth.make_run_keys(tmp_path / "other", needs("adv2")),
    )
    ros.run("uav_duel_learner", "learner", name="learner", env={auth.KEYRING_ENV: str(run["learner"])})
    common = ["--ros-args", "-p", "policy:=actor", "-p", "explore:=true", "-p", "status_period:=0.3"]
    good = ros.run(
        "uav_duel_agents",
        "agent",
        *common,
        "-p",
        "uav:=adv1",
        name="adv1",
        env={auth.KEYRING_ENV: str(run["adv1"])},
    )
    bad = ros.run(
        "uav_duel_agents", "agent", *common, "-p", "uav:=adv2", name="adv2",
        env={auth.KEYRING_ENV: str(other["adv2"])},
    )  # fmt: skip
    with ros_context(ros.domain_id) as ctx:
        probe = Probe(ctx, ["adv1", "adv2"])  # its weights publishers stay silent
        probe.spin_until(
            lambda: (
                probe.counters("adv1").get("weights_accepted", 0) >= 1
                and probe.counters("adv1").get("exploration_accepted", 0) >= 1
                and probe.counters("adv2").get("weights_rejected_bad_signature", 0) >= 1
                and probe.counters("adv2").get("exploration_rejected", 0) >= 1
            ),
            90,
            "the learner's latched weights and exploration at both agents",
        )
        a1 = probe.step("adv1", 1, 0)
        a2 = probe.step("adv2", 1, 0)
        probe.close()
    assert a1.policy_version >= 1 and probe.counters("adv1")["weights_rejected"] == 0
    assert (a2.action, a2.policy_version) == (0, 0) and probe.counters("adv2")["weights_accepted"] == 0
    assert "bad_signature" in probe.last_rejection["adv2"] or "bad_signature" in bad.output()
    assert good.alive() and bad.alive()
