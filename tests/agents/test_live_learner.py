"""The real learner's weights and exploration reach real agents, HMAC-checked (the cross-package contract).

`ros2 run uav_duel_learner learner` publishes version 1 of every red actor at start (latched) and its
exploration temperature; an agent holding the same key flies them, one holding another key rejects them
as bad_tag and keeps sending HOLD with version 0.
"""

from __future__ import annotations

import pytest
from agent_harness import Probe

from support.ros_procs import RosProcesses, ros_context

pytestmark = pytest.mark.ros

KEY = "shared-secret-key-0123456789"


def test_learner_weights_fly_with_the_right_key_and_are_refused_with_another(ros: RosProcesses) -> None:
    ros.run("uav_duel_learner", "learner", name="learner", env={"UAV_DUEL_HMAC_KEY": KEY})
    common = ["--ros-args", "-p", "policy:=actor", "-p", "explore:=true", "-p", "status_period:=0.3"]
    good = ros.run(
        "uav_duel_agents", "agent", *common, "-p", "uav:=adv1", name="adv1", env={"UAV_DUEL_HMAC_KEY": KEY}
    )
    bad = ros.run(
        "uav_duel_agents", "agent", *common, "-p", "uav:=adv2", name="adv2",
        env={"UAV_DUEL_HMAC_KEY": "another-key-0123456789abc"},
    )  # fmt: skip
    with ros_context(ros.domain_id) as ctx:
        probe = Probe(ctx, ["adv1", "adv2"])  # its weights publishers stay silent
        probe.spin_until(
            lambda: (
                probe.counters("adv1").get("weights_accepted", 0) >= 1
                and probe.counters("adv1").get("exploration_accepted", 0) >= 1
                and probe.counters("adv2").get("weights_rejected_bad_tag", 0) >= 1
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
    assert "bad_tag" in probe.last_rejection["adv2"] or "bad_tag" in bad.output()
    assert good.alive() and bad.alive()
