"""Bad parameters files, config files and command-line values: one clear error naming the field, exit 2.

Every node is started as a real process with one mistake at a time (all of them at once: each start costs
seconds on a loaded machine). "One clear error": exactly one ERROR/FATAL record of the node's own (rcl
prints one more line of its own, "[rcl]: Failed to parse global arguments", for a params file that is no
YAML at all, before any node code runs), the offending field or file named in it, no traceback.
Already tested elsewhere: bad arena command-line values (tests/sim), bad agent values (tests/agents),
the learner's gamma and a wrong-typed value (tests/learner_node), invalid swarm files (tests/agents).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fault_support import write_config

from support.ros_procs import Proc, RosProcesses

pytestmark = pytest.mark.ros


def params_file(path: Path, **params: object) -> Path:
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}))
    return path


def own_errors(out: str) -> list[str]:
    return [
        line for line in out.splitlines() if line.startswith(("[ERROR]", "[FATAL]")) and "[rcl]" not in line
    ]


def test_every_node_refuses_a_bad_config_with_one_clear_error(ros: RosProcesses, tmp_path: Path) -> None:
    not_yaml = tmp_path / "not_yaml.yaml"
    not_yaml.write_text("/**:\n  ros__parameters:\n    episodes: [1, 2\n")
    evil = tmp_path / "evil.yaml"
    marker = tmp_path / "PWNED"
    evil.write_text(f'!!python/object/apply:os.system ["touch {marker}"]\n')
    arena, agent, learner, recorder = (
        ("uav_duel_sim", "arena"),
        ("uav_duel_agents", "agent"),
        ("uav_duel_learner", "learner"),
        ("uav_duel_sim", "recorder"),
    )
    cfg_dir = tmp_path / "cfg"
    cfg_dir.mkdir()
    cases: list[tuple[tuple[str, str], list[str], list[str]]] = [
        # (node, arguments, words the one error must contain)
        (arena, ["--params-file", str(params_file(tmp_path / "a1.yaml", episdoes=3))], ["episdoes"]),
        (arena, ["--params-file", str(params_file(tmp_path / "a2.yaml", t_max="ten"))], ["t_max", "ten"]),
        (
            arena,
            ["--params-file", str(params_file(tmp_path / "a3.yaml", first_episode=-2))],
            ["first_episode"],
        ),
        (arena, ["--params-file", str(not_yaml)], [str(not_yaml)]),
        (agent, ["-p", "uav:=adv1", "-p", "polcy:=actor"], ["polcy"]),
        (agent, ["--params-file", str(not_yaml)], [str(not_yaml)]),
        (recorder, ["-p", "histroy:=keep_all", "-p", f"output:={tmp_path / 'b1'}"], ["histroy"]),
        (recorder, ["-p", "compression:=zip", "-p", f"output:={tmp_path / 'b2'}"], ["compression", "zip"]),
        (recorder, ["-p", "history:=sometimes", "-p", f"output:={tmp_path / 'b3'}"], ["history"]),
        (learner, ["-p", "max_udpates:=5"], ["max_udpates"]),
        (learner, ["-p", f"config_file:={write_config(cfg_dir / 'l1.yaml', gama=0.9)}"], ["gama"]),
        (
            learner,
            ["-p", f"config_file:={write_config(cfg_dir / 'l2.yaml', batch_size='big')}"],
            ["batch_size"],
        ),
        (learner, ["-p", f"config_file:={evil}"], [str(evil), "not valid YAML"]),
        (learner, ["-p", f"config_file:={tmp_path / 'missing.yaml'}"], ["config_file", "missing.yaml"]),
        (learner, ["-p", "torch_threads:=0"], ["torch_threads"]),
    ]
    procs: list[tuple[Proc, list[str]]] = []
    for k, ((pkg, exe), args, words) in enumerate(cases):
        procs.append((ros.run(pkg, exe, "--ros-args", *args, name=f"{exe}_{k}"), words))
    for proc, words in procs:
        proc.popen.wait(120)
        out = proc.output()
        assert proc.popen.returncode == 2, (proc.name, out)
        assert "Traceback" not in out, (proc.name, out)
        errors = own_errors(out)
        assert len(errors) == 1 and all(w in errors[0] for w in words), (proc.name, words, out)
    assert not marker.exists(), "a YAML file ran code"


def test_a_swarm_file_with_one_mistake_starts_nothing(ros: RosProcesses, tmp_path: Path) -> None:
    """The swarm validates the whole file before it starts any node (the field's path in the error)."""
    bad = tmp_path / "swarm.yaml"
    bad.write_text(yaml.safe_dump({"episodes": 1, "arenas": [{"red": {"policy": "kamikaze"}}]}))
    proc = ros.run("uav_duel_agents", "swarm", str(bad), name="swarm")
    assert proc.popen.wait(60) == 2
    out = proc.output()
    assert "arenas[0].red.policy" in out and "Traceback" not in out, out
