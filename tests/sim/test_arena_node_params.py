"""The arena node's parameter file: it lists every parameter with its real default, and it loads."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest
import yaml

from support.ros_procs import INSTALL, RosProcesses
from uav_duel_sim.arena_node import NODE_PARAMS
from uav_duel_sim.core.params import ArenaParams

SRC_YAML = Path(__file__).resolve().parents[2] / "ros2_ws" / "src" / "uav_duel_sim" / "config" / "arena.yaml"
INSTALLED_YAML = INSTALL / "uav_duel_sim" / "share" / "uav_duel_sim" / "config" / "arena.yaml"


def test_yaml_sets_exactly_the_node_parameters_at_their_defaults() -> None:
    params = yaml.safe_load(SRC_YAML.read_text())["/**"]["ros__parameters"]
    assert params == {name: opt.default for name, opt in NODE_PARAMS.items()}


def test_yaml_documents_every_arena_field_with_the_core_default() -> None:
    # The ArenaParams fields are listed commented out: the core keeps the one definition of each value.
    listed = dict(re.findall(r"^    # (\w+): (\S+)", SRC_YAML.read_text(), flags=re.MULTILINE))
    defaults = ArenaParams()
    assert list(listed) == [f.name for f in dataclasses.fields(ArenaParams)]
    for name, text in listed.items():
        assert yaml.safe_load(text) == getattr(defaults, name), name


@pytest.mark.ros
def test_installed_params_file_loads_and_a_bad_file_is_refused(ros: RosProcesses, tmp_path: Path) -> None:
    assert INSTALLED_YAML.exists(), "config/arena.yaml is not installed: run `bash setup/setup.sh`"
    quick = ["-p", "episodes:=1", "-p", "t_max:=5", "-p", "red_pilot:=idle", "-p", "blue_pilot:=idle"]
    good = ros.run(
        "uav_duel_sim", "arena", "--ros-args", "--params-file", str(INSTALLED_YAML), *quick, name="good"
    )
    bad_file = tmp_path / "bad.yaml"
    bad_file.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"c_min": 3.0, "episodes": 1}}}))
    bad = ros.run("uav_duel_sim", "arena", "--ros-args", "--params-file", str(bad_file), name="bad")
    for proc in (good, bad):
        proc.popen.wait(60)
    assert good.popen.returncode == 0 and "played 1 episodes: 5 steps" in good.output(), good.output()
    assert bad.popen.returncode == 2 and "'c_min'" in bad.output(), bad.output()
