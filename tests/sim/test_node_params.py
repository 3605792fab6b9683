"""The one parameter spec (uav_duel_sim.node_params): declare, check, refuse typos, read-only, ArenaParams."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from typing import Any

import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter

from support.ros_procs import RosProcesses, next_domain_id, ros_context
from uav_duel_sim.core.params import ArenaParams
from uav_duel_sim.node_params import (
    RETIRED_ENV,
    ConfigError,
    Param,
    arena_param,
    arena_param_table,
    arena_params_from,
    check,
    declare,
    descriptor,
    refuse_changes,
    retired_settings,
)

TABLE = {
    "rate": Param(1.0, "a rate", 0.0, 10.0),
    "count": Param(3, "a count", 1, 100),
    "mode": Param("a", "a mode", choices=("a", "b")),
    "flag": Param(False, "a flag"),
    "envs": Param([0], "arenas", 0, 7),
    "names": Param([""], "names"),
    "live": Param(5, "settable while running", 0, 9, read_only=False),
    "threads": Param(1, "at least one", 1),
    "period": Param(0.5, "a period", 0.0, lo_open=True),
}


@pytest.fixture(scope="module")
def ctx() -> Iterator[object]:
    with ros_context(next_domain_id()) as c:  # in-process nodes only: nothing goes over DDS here
        yield c


def node_with(ctx: object, **overrides: Any) -> Node:
    return Node(
        "spec_test",
        context=ctx,
        parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
    )


def test_defaults_come_back_typed(ctx: object) -> None:
    node = node_with(ctx)
    try:
        values = declare(node, TABLE)
    finally:
        node.destroy_node()
    assert values == {name: opt.default for name, opt in TABLE.items()}
    assert isinstance(values["rate"], float) and isinstance(values["count"], int)


def test_an_integer_is_a_double_and_values_are_checked(ctx: object) -> None:
    node = node_with(ctx, rate=2, count=7, mode="b", envs=[1, 3], names=["x"])
    try:
        values = declare(node, TABLE)
    finally:
        node.destroy_node()
    assert values["rate"] == 2.0 and isinstance(values["rate"], float)
    assert (values["count"], values["mode"], values["envs"], values["names"]) == (7, "b", [1, 3], ["x"])


@pytest.mark.parametrize(
    ("name", "value", "words"),
    [
        ("count", "many", ["'count'", "an integer", "'many'"]),  # bad type
        ("count", 1.5, ["'count'", "an integer", "1.5"]),  # a double for an integer
        ("flag", 1, ["'flag'", "a bool"]),
        ("rate", 11.0, ["'rate'", "11.0", "outside [0, 10]"]),  # out of range
        ("count", 0, ["'count'", "0", "outside [1, 100]"]),
        ("threads", 0, ["'threads'", "outside [1, inf]"]),  # a one-sided range
        ("period", 0.0, ["'period'", "0.0", "outside (0, inf]"]),  # an exclusive bound
        ("mode", "c", ["'mode'", "'c'", "'a', 'b'"]),  # not one of the choices
        ("envs", [0, 9], ["'envs'", "9", "[0, 7]"]),  # an array's range applies to each entry
        ("names", [1, 2], ["'names'", "a list of strings"]),
    ],
)
def test_a_bad_value_is_one_error_naming_parameter_value_and_rule(
    ctx: object, name: str, value: Any, words: list[str]
) -> None:
    node = node_with(ctx, **{name: value})
    try:
        with pytest.raises(ConfigError) as err:
            declare(node, TABLE)
    finally:
        node.destroy_node()
    assert all(w in str(err.value) for w in words), str(err.value)


def test_an_unknown_name_is_refused_and_named(ctx: object) -> None:
    node = node_with(ctx, rat=2.0, cuont=3)
    try:
        with pytest.raises(ConfigError, match=r"unknown parameter.*cuont, rat"):
            declare(node, TABLE)
    finally:
        node.destroy_node()


def test_a_retired_setting_is_refused_saying_what_replaces_it(
    ctx: object, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The shared HMAC key was retired (issue 22): its parameter or environment variable is not taken as a
    typo nor ignored, but refused with the reason and the run keyring that replaces it."""
    for k in RETIRED_ENV:
        monkeypatch.delenv(k, raising=False)
    node = node_with(ctx, key_file="secrets/hmac.key")
    try:
        with pytest.raises(
            ConfigError, match=r"^parameter 'key_file': the shared HMAC key .* retired .*keyring"
        ):
            declare(node, TABLE)
    finally:
        node.destroy_node()
    for name in ("UAV_DUEL_HMAC_KEY", "UAV_DUEL_HMAC_KEY_FILE"):
        with monkeypatch.context() as m:
            m.setenv(name, "x" * 32)
            node = node_with(ctx)
            try:
                with pytest.raises(ConfigError, match=rf"^environment variable {name}: .*docs/faults.md"):
                    declare(node, TABLE)
            finally:
                node.destroy_node()
    assert retired_settings(["rate"], {"UAV_DUEL_HMAC_KEY": ""}) is None  # set but empty: not configured


def test_unknown_names_can_wait_for_a_later_table(ctx: object) -> None:
    # A node whose later parameter names depend on earlier values (the arena's pilot.<uav>).
    node = node_with(ctx, **{"pilot.adv1": "idle"})
    try:
        declare(node, TABLE, refuse_unknown=False)
        later = declare(node, {"pilot.adv1": Param("", "who flies adv1", choices=("", "idle"))})
    finally:
        node.destroy_node()
    assert later == {"pilot.adv1": "idle"}


def test_read_only_is_refused_at_run_time_and_settable_is_not(ctx: object) -> None:
    node = node_with(ctx)
    try:
        declare(node, TABLE)
        (fixed,) = node.set_parameters([Parameter("count", value=4)])
        (live,) = node.set_parameters([Parameter("live", value=6)])
        assert not fixed.successful and "read-only" in fixed.reason
        assert live.successful and node.get_parameter("live").value == 6
        assert node.get_parameter("count").value == 3
    finally:
        node.destroy_node()


def test_descriptor_carries_type_range_choices_and_read_only() -> None:
    d = descriptor("count", TABLE["count"])
    assert d.type == ParameterType.PARAMETER_INTEGER and d.read_only and d.description == "a count"
    assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == (1, 100)
    assert descriptor("rate", TABLE["rate"]).floating_point_range[0].to_value == 10.0
    assert descriptor("mode", TABLE["mode"]).additional_constraints == "one of: a, b"
    assert descriptor("envs", TABLE["envs"]).type == ParameterType.PARAMETER_INTEGER_ARRAY
    assert not descriptor("live", TABLE["live"]).read_only


def test_check_alone_rejects_nan() -> None:
    with pytest.raises(ConfigError, match="'rate'"):
        check("rate", float("nan"), TABLE["rate"])


def test_every_arena_field_is_a_parameter_from_the_core_metadata() -> None:
    table = arena_param_table()
    fields = dataclasses.fields(ArenaParams)
    assert list(table) == [f.name for f in fields]
    for f in fields:
        opt = table[f.name]
        assert opt.default == f.default and f.metadata["description"] in opt.description, f.name
    assert (table["c_min"].lo, table["c_min"].hi) == (-1.0, 1.0)
    assert table["omega_mode"].choices == ("rate", "per_step")
    assert "must match" in arena_param("n_red", "must match").description


def test_arena_values_are_validated_by_the_core_and_the_field_named() -> None:
    values = {name: opt.default for name, opt in arena_param_table().items()}
    assert arena_params_from(values) == ArenaParams()
    with pytest.raises(ConfigError, match="parameter 'spawn_x_far'"):  # a cross-field rule of the core
        arena_params_from({**values, "spawn_x_far": 1.5})


@pytest.mark.ros
def test_a_replay_with_a_misspelt_parameter_exits_2_with_one_error(ros: RosProcesses) -> None:
    proc = ros.run(
        "uav_duel_sim", "replay", "--ros-args", "-p", "bag:=/nonexistent", "-p", "rat:=2.0", name="typo"
    )
    assert proc.popen.wait(60) == 2
    out = proc.output()
    errors = [line for line in out.splitlines() if line.startswith(("[ERROR]", "[FATAL]"))]
    assert len(errors) == 1 and "rat" in errors[0] and "Traceback" not in out, out


def test_refuse_changes_refuses_every_parameter_use_sim_time_included(ctx: object) -> None:
    node = node_with(ctx)
    try:
        declare(node, TABLE)
        assert node.set_parameters([Parameter("live", value=6)])[0].successful  # settable until ...
        refuse_changes(node)  # ... the protocol node is built
        for param in (Parameter("live", value=7), Parameter("use_sim_time", value=True)):
            res = node.set_parameters([param])[0]
            assert not res.successful and "fixed at start" in res.reason, param.name
        assert node.get_parameter("live").value == 6 and not node.get_parameter("use_sim_time").value
    finally:
        node.destroy_node()
