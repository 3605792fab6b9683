"""The swarm file -> process specs function shared by the swarm runner and the launch file (pure tests)."""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path
from typing import Any

import pytest
import yaml

from uav_duel_agents.swarm import (
    SwarmFileError,
    key_needs,
    load_swarm_file,
    make_keys,
    param_literal,
    parse_swarm,
)
from uav_duel_sim import auth

PKG = Path(__file__).resolve().parents[2] / "ros2_ws" / "src" / "uav_duel_agents"
DEFAULT = PKG / "config" / "swarm.yaml"


def minimal(**top: Any) -> dict[str, Any]:
    data: dict[str, Any] = {"episodes": 2, "arenas": [{"namespace": "a1"}]}
    data.update(top)
    return data


def test_default_swarm_file_is_one_arena_with_six_agents() -> None:
    cfg = load_swarm_file(DEFAULT)
    roles = [p.role for p in cfg.processes]
    assert roles == ["arena"] + ["agent"] * 6
    arena = cfg.processes[0]
    assert (arena.package, arena.executable, arena.namespace) == ("uav_duel_sim", "arena", "/arena1")
    assert arena.params["episodes"] == 10 and arena.params["n_red"] == 3
    agents = {p.params["uav"]: p for p in cfg.processes[1:]}
    assert sorted(agents) == ["adv1", "adv2", "adv3", "agt1", "agt2", "agt3"]
    assert {agents[u].params["policy"] for u in ("adv1", "adv2", "adv3")} == {"scripted"}
    assert {agents[u].params["policy"] for u in ("agt1", "agt2", "agt3")} == {"random"}
    assert all(a.namespace == "/arena1" and a.executable == "agent" for a in agents.values())
    # distinct seeds: three random pilots with one seed would fly in unison
    assert len({a.params["seed"] for a in agents.values()}) == 6


def test_several_arenas_get_their_own_namespaces_and_one_learner(tmp_path: Path) -> None:
    data = {
        "episodes": 3,
        "arenas": [
            {"namespace": "arena1", "red": {"policy": "actor", "explore": True}},
            {"namespace": "arena2", "recorder": {"params": {"path": "x.mcap"}}},
        ],
        "learner": {"params": {"algorithm": "cm-maddpg"}},
    }
    cfg = parse_swarm(data, tmp_path)
    names = [p.name for p in cfg.processes]
    assert names == [
        "arena1/arena", "arena1/adv1", "arena1/adv2", "arena1/adv3", "arena1/agt1", "arena1/agt2", "arena1/agt3",
        "arena2/arena", "arena2/adv1", "arena2/adv2", "arena2/adv3", "arena2/agt1", "arena2/agt2", "arena2/agt3",
        "arena2/recorder", "learner",
    ]  # fmt: skip
    by = {p.name: p for p in cfg.processes}
    assert by["arena1/adv1"].params["explore"] is True
    assert by["arena1/adv1"].params["learner_prefix"] == "/learner"
    assert "learner_prefix" not in by["arena1/agt1"].params  # random pilots take no weights
    assert by["arena2/recorder"].namespace == "/arena2" and by["arena2/recorder"].params["path"] == "x.mcap"
    assert (
        by["arena2/recorder"].params["n_red"] == 3
        and by["arena2/recorder"].params["learner_prefix"] == "/learner"
    )
    assert by["learner"].namespace == "" and by["learner"].params["algorithm"] == "cm-maddpg"
    assert by["learner"].params["arena_namespaces"] == ["/arena1", "/arena2"]
    assert by["learner"].params["learner_prefix"] == "/learner"


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"key_file": "secrets/hmac.key", "arenas": [{}]}, "swarm file.key_file"),
        ({"arenas": [{"red": {"policy": "actor", "key_file": "k"}}]}, r"arenas\[0\]\.red\.key_file"),
        ({"arenas": [{"params": {"key_file": "k"}}]}, r"arenas\[0\]\.params\.key_file"),
        ({"arenas": [{}], "learner": {"params": {"key_file": "k"}}}, r"learner\.params\.key_file"),
    ],
)
def test_the_retired_shared_key_is_refused_with_what_replaces_it(data: dict[str, Any], field: str) -> None:
    """The shared HMAC key was retired (issue 22): a swarm file that still names it is refused, saying so and
    pointing at the run's keyring, rather than started without the protection its author believes is on."""
    with pytest.raises(
        SwarmFileError, match=rf"^{field}: the shared HMAC key .* was retired .*keyring"
    ) as err:
        parse_swarm(data)
    assert "docs/faults.md" in str(err.value)


def test_arena_constants_reach_the_agents_and_are_validated() -> None:
    cfg = parse_swarm(minimal(arenas=[{"params": {"r_hit": 1, "mode": "realtime", "t_max": 50}}]))
    arena, agent = cfg.processes[0], cfg.processes[1]
    assert arena.params["r_hit"] == 1.0 and type(arena.params["r_hit"]) is float  # typed as the field
    assert agent.params["r_hit"] == 1.0 and agent.params["t_max"] == 50
    assert "mode" not in agent.params and arena.params["mode"] == "realtime"  # node-only parameter
    with pytest.raises(SwarmFileError, match=r"arenas\[0\]\.params: .*c_min"):
        parse_swarm(minimal(arenas=[{"params": {"c_min": 5.0}}]))


def test_arenas_of_other_team_sizes_and_a_learner_cannot_mix() -> None:
    cfg = parse_swarm(minimal(arenas=[{"n_red": 2, "n_blue": 1}]))
    assert [p.name for p in cfg.processes] == ["arena1/arena", "arena1/adv1", "arena1/adv2", "arena1/agt1"]
    assert cfg.processes[0].params["n_blue"] == 1 and cfg.processes[3].params["n_red"] == 2
    with pytest.raises(SwarmFileError, match="learner: one learner"):
        parse_swarm(minimal(arenas=[{"namespace": "a"}, {"namespace": "b", "n_red": 2}], learner={}))


def test_per_uav_override_and_relative_policy_file(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(
        yaml.safe_dump(
            minimal(
                arenas=[
                    {"agents": {"adv2": {"policy": "actor", "policy_file": "p/red.safetensors", "seed": 7}}}
                ]
            )
        )
    )
    by = {p.name: p for p in load_swarm_file(f).processes}
    assert by["arena1/adv2"].params["policy_file"] == str(tmp_path / "p" / "red.safetensors")
    assert by["arena1/adv2"].params["seed"] == 7
    assert by["arena1/adv1"].params["policy"] == "scripted"


@pytest.mark.parametrize(
    ("data", "field"),
    [
        (minimal(episodez=3), "episodez: unknown key"),
        (minimal(episodes=0), "episodes: expected an integer >= 1"),
        (minimal(on_failure="explode"), "on_failure"),
        ({"episodes": 1}, "arenas"),
        (minimal(arenas=[{"namespace": "a"}, {"namespace": "a"}]), "arenas[1].namespace"),
        (minimal(arenas=[{"namespace": "bad ns!"}]), "arenas[0].namespace"),
        (minimal(arenas=[{"red": {"policy": "kamikaze"}}]), "arenas[0].red.policy"),
        (minimal(arenas=[{"blue": {"polcy": "random"}}]), "arenas[0].blue.polcy: unknown key"),
        (minimal(arenas=[{"agents": {"agt9": {"policy": "idle"}}}]), "arenas[0].agents.agt9: no such UAV"),
        (
            minimal(arenas=[{"agents": {"adv1": {"policy": "idle", "explore": True}}}]),
            "arenas[0].agents.adv1.explore",
        ),
        (minimal(arenas=[{"red": {"policy": "actor", "live_weights": False}}]), "arenas[0].red.policy_file"),
        (minimal(arenas=[{"red": {"policy": "actor", "tau_default": -1}}]), "arenas[0].red.tau_default"),
        (minimal(arenas=[{"red": {"policy": "random", "seed": 3}}]), "arenas[0].red.seed"),
        (minimal(arenas=[{"n_red": 0}]), "arenas[0].n_red"),
        (minimal(arenas=[{"params": {"episodes": 4}}]), "arenas[0].params.episodes"),
        (minimal(arenas=[{"params": {"t_max": {"a": 1}}}]), "arenas[0].params.t_max"),
        (minimal(learner={"parms": {}}), "learner.parms: unknown key"),
        (minimal(learner={"params": {"arena_namespaces": ["x"]}}), "learner.params.arena_namespaces"),
        (minimal(grace_s="soon"), "grace_s"),
    ],
)
def test_invalid_swarm_files_name_the_field(data: dict[str, Any], field: str) -> None:
    with pytest.raises(SwarmFileError) as err:
        parse_swarm(data)
    assert field in str(err.value)


def test_unreadable_or_broken_yaml_is_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(SwarmFileError, match="cannot read"):
        load_swarm_file(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("arenas: [\n")
    with pytest.raises(SwarmFileError, match="not valid YAML"):
        load_swarm_file(bad)
    evil = tmp_path / "evil.yaml"
    evil.write_text("!!python/object/apply:os.system ['true']\n")
    with pytest.raises(SwarmFileError):
        load_swarm_file(evil)  # safe_load: no objects are built from a file


@pytest.mark.parametrize(
    "value", [True, False, 0, -3, 1.0, 1e-5, 2.5e20, -0.25, "adv1", "true", "3", "", [1, 2], ["a", "b"]]
)
def test_param_literals_parse_back_to_the_same_value_and_type(value: Any) -> None:
    back = yaml.safe_load(param_literal(value))
    assert back == value and type(back) is type(value)


def test_ros_args_carry_namespace_node_name_and_parameters() -> None:
    spec = parse_swarm(minimal()).processes[1]
    args = spec.ros_args()
    assert args[:5] == ["--ros-args", "-r", "__ns:=/a1", "-r", "__node:=agent_adv1"]
    assert "-p" in args and 'uav:="adv1"' in args and 'policy:="scripted"' in args


class _Recorder:
    """Stand-in for a launch class: remembers its constructor arguments."""

    made: list[_Recorder] = []  # noqa: RUF012

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs
        _Recorder.made.append(self)


def test_launch_file_builds_the_same_nodes_as_the_runner(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """launch is not installed here: stub its classes and check the nodes the launch file asks for."""
    names = {
        "launch": ["LaunchDescription"],
        "launch.actions": [
            "DeclareLaunchArgument",
            "EmitEvent",
            "LogInfo",
            "OpaqueFunction",
            "RegisterEventHandler",
        ],
        "launch.event_handlers": ["OnProcessExit"],
        "launch.events": ["Shutdown"],
        "launch_ros.actions": ["Node"],
    }
    for mod, classes in names.items():
        m = types.ModuleType(mod)
        for c in classes:
            setattr(m, c, type(c, (_Recorder,), {}))
        monkeypatch.setitem(sys.modules, mod, m)
    subs = types.ModuleType("launch.substitutions")

    class LaunchConfiguration:
        def __init__(self, name: str) -> None:
            self.name = name

        def perform(self, context: Any) -> str:
            return context[self.name]

    subs.LaunchConfiguration = LaunchConfiguration  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "launch.substitutions", subs)
    monkeypatch.setitem(sys.modules, "launch_ros", types.ModuleType("launch_ros"))

    spec = importlib.util.spec_from_file_location("swarm_launch", PKG / "launch" / "swarm.launch.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    _Recorder.made.clear()
    ld = module.generate_launch_description()
    opaque = next(a for a in ld.args[0] if type(a).__name__ == "OpaqueFunction")
    keys = tmp_path / "keys"
    actions = opaque.kwargs["function"](
        {"swarm_file": str(DEFAULT), "keys_dir": str(keys), "insecure": "false"}
    )
    nodes = [a for a in actions if type(a).__name__ == "Node"]
    # each node gets its own keyring of this launch (as from the swarm runner), the recorder none
    for n, p in zip(nodes, load_swarm_file(DEFAULT).processes, strict=True):
        env = n.kwargs["additional_env"]
        ring = {"UAV_DUEL_KEYRING": str(keys / auth.keyring_file_name(p.name))}
        assert env == {**ring, auth.INSECURE_ENV: "0"}, p.name  # fail closed (require_auth), not inherited
        assert auth.load_keyring(env["UAV_DUEL_KEYRING"]) is not None
    insecure = opaque.kwargs["function"]({"swarm_file": str(DEFAULT), "keys_dir": "", "insecure": "true"})
    envs = [a.kwargs.get("additional_env") for a in insecure if type(a).__name__ == "Node"]
    assert envs and all(e == {auth.INSECURE_ENV: "1"} for e in envs)  # no keys, require_auth off
    expected = load_swarm_file(DEFAULT).processes
    got = [
        (
            n.kwargs["package"],
            n.kwargs["executable"],
            n.kwargs["name"],
            n.kwargs["namespace"],
            n.kwargs["parameters"][0],
        )
        for n in nodes
    ]
    assert got == [(p.package, p.executable, p.node_name, p.namespace, p.params) for p in expected]


def test_launch_file_imports_without_launch_installed() -> None:
    spec = importlib.util.spec_from_file_location("swarm_launch2", PKG / "launch" / "swarm.launch.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert callable(module.generate_launch_description)


def test_each_process_is_given_only_the_keys_it_needs(tmp_path: Path) -> None:
    two = {"namespace": "a2"}
    cfg = parse_swarm(minimal(arenas=[{"namespace": "a1", "recorder": {}}, two], learner={}))
    needs = key_needs(cfg)
    uavs = ("adv1", "adv2", "adv3", "agt1", "agt2", "agt3")
    # an arena: its UAVs' action and state links, its feed to the learner, the learner's public key
    assert sorted(needs["a1/arena"].hmac_labels) == sorted(
        [*(f"action:/a1/{u}" for u in uavs), *(f"state:/a1/{u}" for u in uavs), "feed:/a1/"]
    )
    assert needs["a1/arena"].verify and not needs["a1/arena"].sign
    assert needs["a2/arena"].hmac_labels[0] == "action:/a2/adv1" and len(needs["a2/arena"].hmac_labels) == 13
    # an agent: its own two links only (it cannot tag another UAV's actions nor forge its states)
    assert (
        list(needs["a1/agt2"].hmac_labels) == ["action:/a1/agt2", "state:/a1/agt2"]
        and needs["a1/agt2"].verify
    )
    # the learner: signs, and checks every arena's feed (and nothing else)
    assert not needs["a1/agt2"].sign and needs["learner"].sign
    assert sorted(needs["learner"].hmac_labels) == ["feed:/a1/", "feed:/a2/"]
    assert "a1/recorder" not in needs  # it checks nothing: no keys
    first = make_keys(cfg, tmp_path / "k")
    run1 = auth.load_keyring(first["a2/adv1"])
    again = make_keys(cfg, tmp_path / "k")  # the same directory, a new run: every keyring replaced
    run2 = auth.load_keyring(again["a2/adv1"])
    assert run1 is not None and run2 is not None and run1.run_id != run2.run_id
    assert sorted(p.name for p in (tmp_path / "k").iterdir()) == sorted(p.name for p in again.values())


def test_compose_gives_every_node_only_its_own_keyring_unprivileged_and_read_only() -> None:
    """docker/compose.yaml (not runnable here: no Docker) is valid YAML whose `keys` service makes the keys of
    docker/swarm.yaml and moves each process's keyring (key_needs) into a volume of its service's own; every
    node container mounts only that volume, read-only, the recorder none; all run as uid 1000 on a read-only
    root file system (issue 22, item 3)."""
    import re

    import yaml

    repo = Path(__file__).resolve().parents[2]
    compose = yaml.safe_load((repo / "docker" / "compose.yaml").read_text())
    services = compose["services"]
    keys = services.pop("keys")
    script = keys["command"][-1]
    assert "--make-keys /tmp/keys" in script and "/uav_duel/docker/swarm.yaml" in script
    needs = key_needs(parse_swarm(yaml.safe_load((repo / "docker" / "swarm.yaml").read_text())))
    moved = dict(re.findall(r"^mv /tmp/keys/(\S+) /keys/(\w+)/keyring\.json$", script, re.MULTILINE))
    # every process's keyring goes to the service of its name, into that service's volume only
    assert moved == {auth.keyring_file_name(p): p.split("/")[-1] for p in needs}
    assert sorted(keys["volumes"]) == sorted(f"keys_{s}:/keys/{s}" for s in moved.values())
    assert keys["network_mode"] == "none"
    for name, svc in {**services, "keys": keys}.items():
        assert svc["user"] == "1000:1000" and svc["read_only"] is True and "/tmp" in svc["tmpfs"], name
    for name, svc in services.items():
        assert svc["depends_on"]["keys"]["condition"] == "service_completed_successfully", name
        assert svc["environment"]["ROS_DOMAIN_ID"] == "42", name
        key_mounts = [v for v in svc["volumes"] if v.startswith("keys")]
        if name in moved.values():
            assert key_mounts == [f"keys_{name}:/keys:ro"], name  # its own volume only, read-only
            assert svc["environment"]["UAV_DUEL_KEYRING"] == "/keys/keyring.json", name
        else:  # the recorder checks nothing: no key at all
            assert key_mounts == [] and "UAV_DUEL_KEYRING" not in svc["environment"], name
    assert "recorder" in services and set(moved.values()) == set(services) - {"recorder"}
    assert sorted(compose["volumes"]) == sorted(f"keys_{s}" for s in moved.values())
