"""learner/config/learner.yaml, the learner node's installed defaults file, lists every node parameter at its
default (the parameter table in learner_node.py is the one definition; the file must not drift from it)."""

from __future__ import annotations

from pathlib import Path

import yaml

from uav_duel_learner.learner_node import PARAMETERS

YAML = Path(__file__).resolve().parents[2] / "learner" / "config" / "learner.yaml"


def test_yaml_sets_exactly_the_node_parameters_at_their_defaults() -> None:
    params = yaml.safe_load(YAML.read_text())["/**"]["ros__parameters"]
    assert params == {name: p.default for name, p in PARAMETERS.items()}
