"""The multi-host shape of docker/compose.yaml over a real network: one network namespace per role.

Namespaces uavd-<run>-ar (the arena), -ag (the six agents), -le (the learner and the recorder), each with
one veth to a bridge in a fourth namespace -br; addresses 10.203.<n>.0/24 inside those namespaces only,
loopback up, a 224.0.0.0/4 route on the veth; the root namespace's interfaces are never touched, and
everything is deleted at the end, failure or not. Fast DDS is restricted to UDPv4
(FASTDDS_BUILTIN_TRANSPORTS): no shared memory, so every sample really crosses a veth and the bridge.
Discovery: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (multicast); ROS_STATIC_PEERS is the fallback where
multicast does not pass (UAV_DUEL_NETNS_STATIC_PEERS=1 forces it).

What it shows: discovery across the interfaces, full episodes in lockstep, the learner's weights
delivered to the agents (the red actions carry the learner's rising versions), transitions delivered to
the learner; and that the default LOCALHOST range is honoured: an arena left on it in its own namespace
never sees the agents (with multicast discovery; peers that list its address in ROS_STATIC_PEERS do
reach it, which the static-peers run pins). Runs only as root where `ip netns` works (else skipped,
saying why).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fault_support import LEARNER_PARAMS, NAMES, RED, ros_args, write_config
from rclpy.serialization import deserialize_message

from support.ros_procs import Proc, RosProcesses, executable, wait_for
from uav_duel_msgs.msg import (
    ArenaState,
    ArenaStateBatch,
    EpisodeResult,
    NodeStatus,
    RolloutBatch,
    TransitionBatch,
    UavAction,
)
from uav_duel_sim import convert
from uav_duel_sim.bag.mcap_bag import iter_raw_messages

pytestmark = pytest.mark.ros

T_MAX, EPISODES = 20, 20
# Then a batched arena over the same network: 512 arenas make a 101 KB ArenaStateBatch per step (above the
# 64 KB of one UDP datagram: fragmented), rollouts of 10 steps ~0.74 MB.
BATCH_N, BATCH_ROUNDS, BATCH_STEPS = 512, 2, 10


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check, timeout=30)


def _netns_unavailable() -> str:
    if os.geteuid() != 0:
        return "needs root (ip netns)"
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2)"
    probe = f"uavd-probe-{uuid.uuid4().hex[:6]}"
    try:
        r = _ip("netns", "add", probe, check=False)
        if r.returncode != 0:
            return f"`ip netns add` fails here: {r.stderr.strip()}"
    finally:
        _ip("netns", "del", probe, check=False)
    return ""


class Net:
    """The namespaces, the bridge and the veths of one test run (deleted by `close`)."""

    ROLES = ("ar", "ag", "le")

    def __init__(self) -> None:
        run = uuid.uuid4().hex[:6]
        self.ns = {role: f"uavd-{run}-{role}" for role in (*self.ROLES, "br")}
        self.subnet = f"10.203.{int(run, 16) % 250 + 1}"
        self.addr = {role: f"{self.subnet}.{k + 1}" for k, role in enumerate(self.ROLES)}
        self.created: list[str] = []

    def up(self) -> None:
        br = self.ns["br"]
        for name in self.ns.values():
            _ip("netns", "add", name)
            self.created.append(name)
        _ip("-n", br, "link", "add", "br0", "type", "bridge", "mcast_snooping", "0")
        _ip("-n", br, "link", "set", "br0", "up")
        for k, role in enumerate(self.ROLES):
            ns, port = self.ns[role], f"vb{k}"
            # Made inside the bridge's namespace, its peer moved straight into the role's namespace.
            _ip("-n", br, "link", "add", port, "type", "veth", "peer", "name", "eth0", "netns", ns)
            _ip("-n", br, "link", "set", port, "master", "br0", "up")
            _ip("-n", ns, "addr", "add", f"{self.addr[role]}/24", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", "eth0")

    def port_bytes(self, role: str) -> int:
        """Bytes through the bridge port of `role` (both directions)."""
        k = self.ROLES.index(role)
        base = f"/sys/class/net/vb{k}/statistics"
        out = subprocess.run(
            ["ip", "netns", "exec", self.ns["br"], "cat", f"{base}/rx_bytes", f"{base}/tx_bytes"],
            capture_output=True, text=True, check=True, timeout=30,
        )  # fmt: skip
        return sum(int(x) for x in out.stdout.split())

    def close(self) -> None:
        for name in reversed(self.created):  # deleting a namespace deletes its veth ends and the bridge
            _ip("netns", "del", name, check=False)


@pytest.fixture
def net() -> Net:
    why = _netns_unavailable()
    if why:
        pytest.skip(why)
    n = Net()
    try:
        n.up()
        yield n
    finally:
        n.close()
        left = _ip("netns", "list", check=False).stdout
        assert not any(name in left for name in n.ns.values()), left


def test_arena_agents_and_learner_in_separate_network_namespaces(
    ros: RosProcesses, net: Net, tmp_path: Path
) -> None:
    static = os.environ.get("UAV_DUEL_NETNS_STATIC_PEERS") == "1"
    dds = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}

    def env(role: str) -> dict[str, str]:
        if not static:
            return dds
        peers = ";".join(a for r, a in net.addr.items() if r != role)
        return {**dds, "ROS_STATIC_PEERS": peers}

    def start(
        role: str, pkg: str, exe: str, *args: str, name: str, extra: dict[str, str] | None = None
    ) -> Proc:
        argv = ["ip", "netns", "exec", net.ns[role], str(executable(pkg, exe)), *args]
        return ros.start(argv, name=name, env={**env(role), **(extra or {})})

    bag = tmp_path / "bag"
    learner = start(
        "le", "uav_duel_learner", "learner", "--ros-args", "--params-file", str(LEARNER_PARAMS),
        "-p", f"config_file:={write_config(tmp_path / 'learner.yaml', updates_per_step=0.25)}",
        "-p", "publish_every_updates:=5", "-p", "status_period:=0.5", name="learner",
    )  # fmt: skip
    recorder = start(
        "le", "uav_duel_sim", "recorder", *ros_args(output=bag, flush_period=0.5, arena_messages="both"),
        name="recorder",
    )  # fmt: skip
    agents = []
    for k, uav in enumerate(NAMES):
        policy = {"policy": "actor"} if uav in RED else {"policy": "random", "seed": k + 1}
        agents.append(start("ag", "uav_duel_agents", "agent", *ros_args(uav=uav, **policy), name=uav))
    wait_for(lambda: "fresh start" in learner.output(), 120, "the learner to start")
    # The default range, LOCALHOST, is honoured: an arena left on it does not find the agents next door.
    lonely = start(
        "ar", "uav_duel_sim", "arena",
        *ros_args(episodes=1, t_max=1, start_wait_s=6.0, action_timeout_s=0.1, start_min_subscribers=6),
        # (no static peers for it: ROS_STATIC_PEERS is used whatever the range, LOCALHOST included)
        name="arena_localhost", extra={"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": ""},
    )  # fmt: skip
    assert lonely.popen.wait(90) == 0, lonely.output()
    if not static:
        assert "starting anyway: only 0 action publishers and 0 state subscribers" in lonely.output()
    else:
        # Peers that name this host in their ROS_STATIC_PEERS reach it even on LOCALHOST: the range limits
        # what a participant announces and looks for, it is no firewall (docs/faults.md).
        assert "starting: 6 action publishers" in lonely.output(), lonely.output()
    before = {role: net.port_bytes(role) for role in Net.ROLES}

    arena = start(
        "ar", "uav_duel_sim", "arena",
        # (the learner's and the recorder's transition readers matched first: a rehearsal's learner missed
        # the first 3 of 20 episodes, its count starting at the first batch it saw)
        *ros_args(episodes=EPISODES, t_max=T_MAX, action_timeout_s=3.0, start_min_subscribers=7,
                  start_min_transition_subscribers=2, start_wait_s=90.0, markers_rate_hz=0.0),
        name="arena",
    )  # fmt: skip
    assert arena.popen.wait(240) == 0, arena.output()
    out = arena.output()
    assert "starting: 6 action publishers and 7 state subscribers and 2 transitions" in out, out
    assert f"played {EPISODES} episodes: {EPISODES * T_MAX} steps" in out, out
    single_bytes = {role: net.port_bytes(role) - before[role] for role in Net.ROLES}

    # The same agents, learner and recorder with a batched arena: large samples over UDP.
    batched = start(
        "ar", "uav_duel_sim", "arena",
        # (a new participant: the learner's and the recorder's readers must be matched over the net first)
        *ros_args(n_envs=BATCH_N, episodes=BATCH_N * BATCH_ROUNDS, t_max=T_MAX, first_episode=1000,
                  transition_batch_steps=BATCH_STEPS, action_timeout_s=10.0, start_min_subscribers=7,
                  start_min_transition_subscribers=2, start_wait_s=90.0, markers_rate_hz=0.0,
                  exit_ack_wait_s=15.0),  # a lost fragment is repaired only while the writer lives
        name="arena_batched",
    )  # fmt: skip
    assert batched.popen.wait(400) == 0, batched.output()
    out = batched.output()
    assert "starting: 6 action publishers and 7 state subscribers and 2 transitions" in out, out
    assert f"played {BATCH_N * BATCH_ROUNDS} episodes: {BATCH_ROUNDS * T_MAX} steps, 0 defaulted" in out, out
    for p in (learner, recorder, *agents):
        assert p.alive(), p.output()
    assert recorder.stop(30) == 0, recorder.output()
    crossed = {role: net.port_bytes(role) - before[role] for role in Net.ROLES}
    assert learner.stop(30) == 0, learner.output()

    # Everything below crossed the bridge: the recorder sits with the learner, away from arena and agents.
    results = [
        deserialize_message(r.data, EpisodeResult) for r in iter_raw_messages(bag, ["/episode_result"])
    ]
    assert [r.episode for r in results] == list(range(EPISODES))
    steps = {
        (s.episode, s.step)
        for s in (deserialize_message(r.data, ArenaState) for r in iter_raw_messages(bag, ["/arena/state"]))
    }
    assert all((e, t) in steps for e in range(EPISODES) for t in range(T_MAX + 1)), "a state did not cross"
    actions = [deserialize_message(r.data, UavAction) for r in iter_raw_messages(bag, ["/actions"])]
    red = [a.policy_version for a in actions if a.name in RED]
    assert max(red) >= 2 and red[-1] == max(red), "the learner's updated weights did not reach the agents"
    batches = [
        convert.transitions_from_msg(deserialize_message(r.data, TransitionBatch))
        for r in iter_raw_messages(bag, ["/transitions"])
    ]
    assert sum(b.n_steps for b in batches) == EPISODES * T_MAX and not any(b.defaulted.any() for b in batches)
    status = [
        deserialize_message(r.data, NodeStatus) for r in iter_raw_messages(bag, ["/learner/node_status"])
    ]
    c = dict(zip(status[-1].counter_names, status[-1].counter_values, strict=True))
    assert c["batches_received"] >= 1 and c["batches_lost"] == 0 and c["weights_published"] >= 2, c
    assert all(b > 100_000 for b in crossed.values()), crossed  # every role's port carried the traffic
    # The batched run crossed too: every state batch reached the recorder, every rollout the learner.
    states = [
        convert.state_batch_from_msg(deserialize_message(r.data, ArenaStateBatch))
        for r in iter_raw_messages(bag, ["/arena/state_batch"])
    ]
    assert {(s.episode, s.step) for s in states} == {
        (1000 + r * BATCH_N, t) for r in range(BATCH_ROUNDS) for t in range(T_MAX + 1)
    }, "a state batch did not cross"  # (a re-sent state, when actions were slow, is there twice)
    rollouts = [
        convert.rollout_from_msg(deserialize_message(r.data, RolloutBatch))
        for r in iter_raw_messages(bag, ["/rollouts"])
    ]
    assert sum(r.n_steps for r in rollouts) == BATCH_ROUNDS * T_MAX and not any(
        r.defaulted.any() for r in rollouts
    )
    assert c["transitions_received"] == EPISODES * T_MAX + BATCH_ROUNDS * T_MAX * BATCH_N, c
    # Figures, not assertions: the batched lockstep over the veths, and what large samples cost.
    stamps = [r.log_time for r in iter_raw_messages(bag, ["/arena/state_batch"])]
    wall = (max(stamps) - min(stamps)) / 1e9
    steps = BATCH_ROUNDS * (T_MAX + 1) - 1
    print(
        f"bytes through the bridge ports: {crossed} (single arena: {single_bytes}); discovery: "
        f"{'static peers' if static else 'multicast'}; batched N = {BATCH_N} over UDP: {steps / wall:.1f} steps/s "
        f"= {steps * BATCH_N / wall:,.0f} arena-steps/s, ArenaStateBatch {len(next(iter_raw_messages(bag, ['/arena/state_batch'])).data):,} B, "
        f"RolloutBatch {max(len(r.data) for r in iter_raw_messages(bag, ['/rollouts'])):,} B"
    )
