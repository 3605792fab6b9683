"""What a swarm runs: the swarm file's schema, validated, as one ProcessSpec per node process.

Pure (yaml + the core's ArenaParams and schedule, no ROS, no processes): the swarm runner (`run.Swarm`)
and the launch file ``launch/swarm.launch.py`` both build their nodes from ``parse_swarm``, so that the
two cannot drift apart. The format is documented in docs/agents.md and in config/swarm.yaml (the default
swarm). Each node's parameters travel on its command line (``--ros-args -p name:=value``,
``ProcessSpec.ros_args``), not in parameter files.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from uav_duel_agents.policy_file import FLIGHTS, POLICIES
from uav_duel_sim.core.params import ArenaParams, uav_names
from uav_duel_sim.core.schedule import parse_pilot_schedule
from uav_duel_sim.node_params import RETIRED_PARAMETERS

ON_FAILURE = ("stop", "continue", "restart")  # restart: agents (as ROS 2 launch's respawn), else stop

# Executables of the swarm's node kinds: (package, executable), as `ros2 run` names them.
ARENA_EXE = ("uav_duel_sim", "arena")
AGENT_EXE = ("uav_duel_agents", "agent")
LEARNER_EXE = ("uav_duel_learner", "learner")
RECORDER_EXE = ("uav_duel_sim", "recorder")
VIEWER_EXE = ("uav_duel_sim", "viewer")

_TOP_KEYS = {
    "episodes", "on_failure", "restart_limit", "restart_delay_s", "grace_s", "learner_prefix", "arenas",
    "learner", "viewer",
}  # fmt: skip
_ARENA_KEYS = {
    "namespace",
    "seed",
    "n_red",
    "n_blue",
    "params",
    "red",
    "blue",
    "agents",
    "recorder",
    "opponents",
}
_AGENT_KEYS = {
    "policy",
    "policy_file",
    "actor_name",
    "live_weights",
    "mirror",
    "explore",
    "tau_default",
    "flight",
    "seed",
    "command_timeout_s",
    "reanswer",
}
_NODE_KEYS = {"params"}

_ARENA_DEFAULTS = ArenaParams().to_dict()  # every ArenaParams field is an arena and an agent parameter

# A ROS parameter value: a scalar or a homogeneous list of scalars.
ParamValue = bool | int | float | str | list[Any]


class SwarmFileError(ValueError):
    """A swarm file that is not valid; the text names the field (e.g. ``arenas[0].agents.adv1.policy``)."""


@dataclass(frozen=True)
class ProcessSpec:
    """One node process of the swarm: what to run, where, with which parameters."""

    name: str  # label for the output prefix and reports, e.g. "arena1/adv2"
    role: str  # arena | agent | learner | recorder
    package: str
    executable: str
    namespace: str = ""  # "" (root) or "/arena1"
    node_name: str | None = None
    params: dict[str, ParamValue] = field(default_factory=dict)

    def ros_args(self) -> list[str]:
        """The ``--ros-args`` part of the command line (namespace, node name, parameters)."""
        out = ["--ros-args"]
        if self.namespace:
            out += ["-r", f"__ns:={self.namespace}"]
        if self.node_name:
            out += ["-r", f"__node:={self.node_name}"]
        for key, value in self.params.items():
            out += ["-p", f"{key}:={param_literal(value)}"]
        return out

    def argv(self, executable_path: str | os.PathLike[str]) -> list[str]:
        return [str(executable_path), *self.ros_args()]


@dataclass(frozen=True)
class SwarmConfig:
    processes: list[ProcessSpec]
    on_failure: str = "stop"
    grace_s: float = 5.0
    source: str = ""
    # on_failure: restart: a dead agent is started again (its own keyring) after restart_delay_s, doubling
    # with each restart of that agent; after restart_limit restarts of one agent its next death stops the swarm
    restart_limit: int = 3
    restart_delay_s: float = 1.0


def param_literal(value: ParamValue) -> str:
    """A parameter value as the YAML literal that ``--ros-args -p name:=VALUE`` parses back to it.

    Strings are always quoted, so that "true" or "3" stay strings; floats always carry a dot, so that
    they are not read back as integers or (``1e-05``) as strings.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        if "e" in text and "." not in text:
            mantissa, exponent = text.split("e")
            text = f"{mantissa}.0e{exponent}"
        elif "." not in text and "e" not in text:
            text += ".0"
        return text
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(param_literal(v) for v in value) + "]"
    raise TypeError(f"unsupported parameter value {value!r}")


# --- validation helpers -------------------------------------------------------------------------------
def _mapping(value: Any, where: str, allowed: set[str]) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise SwarmFileError(f"{where}: expected a mapping, got {type(value).__name__}")
    for key in value:
        if not isinstance(key, str):
            raise SwarmFileError(f"{where}: key {key!r} is not a string")
        if key in RETIRED_PARAMETERS:  # said why, not "unknown key": the user believes it still protects
            raise SwarmFileError(f"{where}.{key}: {RETIRED_PARAMETERS[key]}")
        if key not in allowed:
            raise SwarmFileError(f"{where}.{key}: unknown key (allowed: {', '.join(sorted(allowed))})")
    return value


def _int(value: Any, where: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise SwarmFileError(f"{where}: expected an integer >= {minimum}, got {value!r}")
    return value


def _float(value: Any, where: str, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SwarmFileError(f"{where}: expected a number, got {value!r}")
    if positive and value <= 0:
        raise SwarmFileError(f"{where}: must be > 0, got {value!r}")
    return float(value)


def _bool(value: Any, where: str) -> bool:
    if not isinstance(value, bool):
        raise SwarmFileError(f"{where}: expected true or false, got {value!r}")
    return value


def _str(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value:
        raise SwarmFileError(f"{where}: expected a non-empty string, got {value!r}")
    return value


def _choice(value: Any, where: str, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise SwarmFileError(f"{where}: {value!r} is not one of {', '.join(choices)}")
    return value


def _params(value: Any, where: str) -> dict[str, ParamValue]:
    """Free-form node parameters: names to scalars or lists of scalars (what a ROS parameter can hold)."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise SwarmFileError(f"{where}: expected a mapping of parameter names to values")
    out: dict[str, ParamValue] = {}
    for key, v in value.items():
        if not isinstance(key, str) or not key:
            raise SwarmFileError(f"{where}: parameter name {key!r} is not a string")
        here = f"{where}.{key}"
        if key in RETIRED_PARAMETERS:
            raise SwarmFileError(f"{here}: {RETIRED_PARAMETERS[key]}")
        if isinstance(v, float) and not math.isfinite(v):
            raise SwarmFileError(f"{here}: {v!r} is not a finite number")
        if isinstance(v, list):
            if not v or not all(isinstance(x, bool | int | float | str) for x in v):
                raise SwarmFileError(f"{here}: a list parameter must be a non-empty list of scalars")
            if len({type(x) for x in v}) != 1:
                raise SwarmFileError(f"{here}: a list parameter must hold values of one type")
        elif not isinstance(v, bool | int | float | str):
            raise SwarmFileError(f"{here}: {v!r} is not a scalar or a list of scalars")
        out[key] = v
    return out


def _namespace(value: Any, where: str) -> str:
    ns = _str(value, where).strip("/")
    parts = ns.split("/")
    if not all(p and (p[0].isalpha() or p[0] == "_") and p.replace("_", "a").isalnum() for p in parts):
        raise SwarmFileError(f"{where}: {value!r} is not a valid ROS namespace (letters, digits, _ and /)")
    return "/" + ns


def _resolve_path(path: str, base_dir: Path) -> str:
    p = Path(os.path.expanduser(path))
    return str(p if p.is_absolute() else (base_dir / p).resolve())


# --- the swarm file -> process specs (pure, shared with launch/swarm.launch.py) -------------------------
def parse_swarm(data: Any, base_dir: str | os.PathLike[str] = ".", source: str = "") -> SwarmConfig:
    """Validate a loaded swarm file and return the processes it starts (see docs/agents.md).

    Relative paths (policy files) are taken relative to ``base_dir``, the swarm file's folder.
    Raises SwarmFileError naming the first invalid field.
    """
    base = Path(base_dir)
    top = _mapping(data, "swarm file", _TOP_KEYS)
    if not top:
        raise SwarmFileError("swarm file: empty (it needs at least `arenas:`)")
    episodes = _int(top.get("episodes", 1), "episodes", 1)
    on_failure = _choice(top.get("on_failure", "stop"), "on_failure", ON_FAILURE)
    grace_s = _float(top.get("grace_s", 5.0), "grace_s")
    restart_limit = _int(top.get("restart_limit", 3), "restart_limit", 1)
    restart_delay_s = _float(top.get("restart_delay_s", 1.0), "restart_delay_s")
    learner_prefix = "/" + _str(top.get("learner_prefix", "/learner"), "learner_prefix").strip("/")
    arenas = top.get("arenas")
    if not isinstance(arenas, list) or not arenas:
        raise SwarmFileError("arenas: expected a non-empty list of arenas")

    procs: list[ProcessSpec] = []
    seen_ns: set[str] = set()
    for i, arena_data in enumerate(arenas):
        where = f"arenas[{i}]"
        arena = _mapping(arena_data, where, _ARENA_KEYS)
        ns = _namespace(arena.get("namespace", f"arena{i + 1}"), f"{where}.namespace")
        if ns in seen_ns:
            raise SwarmFileError(f"{where}.namespace: {ns} is used by two arenas")
        seen_ns.add(ns)
        label = ns.strip("/")
        n_red = _int(arena.get("n_red", 3), f"{where}.n_red", 1)
        n_blue = _int(arena.get("n_blue", 3), f"{where}.n_blue", 1)
        seed = _int(arena.get("seed", i), f"{where}.seed", 0)
        arena_params: dict[str, ParamValue] = {
            "episodes": episodes,
            "seed": seed,
            "n_red": n_red,
            "n_blue": n_blue,
        }
        extra = _params(arena.get("params"), f"{where}.params")
        for key in extra:
            if key in arena_params:
                raise SwarmFileError(f"{where}.params.{key}: set it as {where}.{key} (or top-level episodes)")
        # ArenaParams fields go to the agents too (their pilots and observation must match the arena's);
        # an integer written for a float field is taken as that float (ROS parameters are typed).
        shared: dict[str, ParamValue] = {}
        for key, value in extra.items():
            if key in _ARENA_DEFAULTS:
                if (
                    isinstance(_ARENA_DEFAULTS[key], float)
                    and isinstance(value, int)
                    and not isinstance(value, bool)
                ):
                    value = extra[key] = float(value)
                shared[key] = value
        try:
            ArenaParams.from_dict({"n_red": n_red, "n_blue": n_blue, **shared})
        except ValueError as e:
            raise SwarmFileError(f"{where}.params: {e}") from None
        arena_params.update(extra)
        # The opponents' schedule (uav_duel_sim.core.schedule): the arena keeps the place and announces the
        # phase; the agents with `policy: schedule` fly that phase's pilots. One JSON text for both.
        schedule_text = ""
        if arena.get("opponents") is not None:
            try:
                parse_pilot_schedule(arena["opponents"], gates=True, what=f"{where}.opponents")
            except ValueError as e:
                raise SwarmFileError(str(e)) from None
            if _int(extra.get("n_envs", 1), f"{where}.params.n_envs", 1) < 2:
                raise SwarmFileError(
                    f"{where}.opponents: needs params.n_envs > 1 (the batched arena announces the phase)"
                )
            schedule_text = json.dumps(arena["opponents"])
            arena_params["opponent_schedule"] = schedule_text
        procs.append(ProcessSpec(f"{label}/arena", "arena", *ARENA_EXE, ns, "arena", arena_params))

        names = uav_names(n_red, n_blue)
        team_default = {
            "red": _agent(arena.get("red", {"policy": "scripted"}), f"{where}.red", base, team_level=True),
            "blue": _agent(arena.get("blue", {"policy": "random"}), f"{where}.blue", base, team_level=True),
        }
        overrides = arena.get("agents") or {}
        if not isinstance(overrides, dict):
            raise SwarmFileError(f"{where}.agents: expected a mapping of UAV names to agent settings")
        for uav in overrides:
            if uav not in names:
                raise SwarmFileError(
                    f"{where}.agents.{uav}: no such UAV in this arena (UAVs: {', '.join(names)})"
                )
        for k, uav in enumerate(names):
            team = "red" if k < n_red else "blue"
            settings = dict(team_default[team])
            where_uav = f"{where}.{team}"
            if uav in overrides:
                where_uav = f"{where}.agents.{uav}"
                own = _agent(overrides[uav], where_uav, base, team_level=False)
                if own.get("policy", settings["policy"]) != settings["policy"]:
                    settings = {}  # another policy: the team's settings for its policy do not apply
                settings.update(own)
            _check_agent(settings, where_uav)
            if settings["policy"] == "schedule":
                if not schedule_text:
                    raise SwarmFileError(
                        f"{where_uav}.policy: schedule needs {where}.opponents (the schedule)"
                    )
                settings["pilot_schedule"] = schedule_text
            params: dict[str, ParamValue] = {"uav": uav, "n_red": n_red, "n_blue": n_blue, **shared}
            # A distinct, reproducible seed per UAV unless one is given (equal seeds would fly in unison).
            params["seed"] = seed * 1000 + k + 1
            params.update(settings)
            if settings["policy"] == "actor":
                params["learner_prefix"] = learner_prefix
            procs.append(ProcessSpec(f"{label}/{uav}", "agent", *AGENT_EXE, ns, f"agent_{uav}", params))

        if arena.get("recorder") is not None:
            rec = _mapping(arena["recorder"], f"{where}.recorder", _NODE_KEYS)
            rec_params: dict[str, ParamValue] = {
                "n_red": n_red,
                "n_blue": n_blue,
                "learner_prefix": learner_prefix,
                # the messages this arena speaks (n_envs > 1: the batched ones)
                "arena_messages": "batched"
                if _int(extra.get("n_envs", 1), f"{where}.params.n_envs", 1) > 1
                else "single",
            }
            own = _params(rec.get("params"), f"{where}.recorder.params")
            for key in own:
                if key in rec_params:
                    raise SwarmFileError(f"{where}.recorder.params.{key}: the swarm sets it (from the arena)")
            rec_params.update(own)  # arena_namespaces defaults to the recorder's own: this arena's
            procs.append(
                ProcessSpec(f"{label}/recorder", "recorder", *RECORDER_EXE, ns, "recorder", rec_params)
            )

    if top.get("learner") is not None:
        learner = _mapping(top["learner"], "learner", _NODE_KEYS)
        sizes = {(p.params["n_red"], p.params["n_blue"]) for p in procs if p.role == "arena"}
        if len(sizes) != 1:
            raise SwarmFileError(
                f"learner: one learner needs arenas of one team size, these have {sorted(sizes)}"
            )
        ((n_red, n_blue),) = sizes
        l_params: dict[str, ParamValue] = {
            "learner_prefix": learner_prefix,
            "arena_namespaces": [p.namespace for p in procs if p.role == "arena"],
            "n_red": n_red,
            "n_blue": n_blue,
        }
        extra = _params(learner.get("params"), "learner.params")
        for key in extra:
            if key in l_params:
                raise SwarmFileError(
                    f"learner.params.{key}: the swarm sets it (from the top level and the arenas)"
                )
        l_params.update(extra)
        procs.append(ProcessSpec("learner", "learner", *LEARNER_EXE, "", "learner", l_params))
    if top.get("viewer") is not None:
        # The Foxglove viewer of every arena (docs/viewer.md); it takes the commands of the human-flown UAVs
        # from its clients (docs/play.md).
        viewer = _mapping(top["viewer"], "viewer", _NODE_KEYS)
        arenas_of = [p for p in procs if p.role == "arena"]
        sizes = {(p.params["n_red"], p.params["n_blue"]) for p in arenas_of}
        if len(sizes) != 1:
            raise SwarmFileError(
                f"viewer: one viewer needs arenas of one team size, these have {sorted(sizes)}"
            )
        ((n_red, n_blue),) = sizes
        humans = sorted(
            {str(p.params["uav"]) for p in procs if p.role == "agent" and p.params["policy"] == "human"}
        )
        v_params: dict[str, ParamValue] = {
            "arena_namespaces": [p.namespace for p in arenas_of],
            "n_red": n_red,
            "n_blue": n_blue,
            "learner_prefix": learner_prefix,
            "command_uavs": humans or [""],
        }
        extra = _params(viewer.get("params"), "viewer.params")
        for key in extra:
            if key in v_params:
                raise SwarmFileError(f"viewer.params.{key}: the swarm sets it (from the arenas and agents)")
        v_params.update(extra)
        procs.append(ProcessSpec("viewer", "viewer", *VIEWER_EXE, "", "viewer", v_params))
    return SwarmConfig(procs, on_failure, grace_s, source, restart_limit, restart_delay_s)


def _agent(value: Any, where: str, base: Path, team_level: bool) -> dict[str, Any]:
    """One agent's (or a team's default) settings, types validated; _check_agent checks the combination."""
    a = _mapping(value, where, _AGENT_KEYS)
    out: dict[str, Any] = {}
    if "policy" in a:
        out["policy"] = _choice(a["policy"], f"{where}.policy", POLICIES)
    elif team_level:
        raise SwarmFileError(f"{where}.policy: missing (one of {', '.join(POLICIES)})")
    if "policy_file" in a:
        out["policy_file"] = _resolve_path(_str(a["policy_file"], f"{where}.policy_file"), base)
    if "actor_name" in a:
        out["actor_name"] = _str(a["actor_name"], f"{where}.actor_name")
    for key in ("live_weights", "explore", "mirror"):
        if key in a:
            out[key] = _bool(a[key], f"{where}.{key}")
    if "tau_default" in a:
        out["tau_default"] = _float(a["tau_default"], f"{where}.tau_default")
    if "flight" in a:
        out["flight"] = _choice(a["flight"], f"{where}.flight", FLIGHTS)
    if "command_timeout_s" in a:  # policy human (docs/play.md)
        out["command_timeout_s"] = _float(a["command_timeout_s"], f"{where}.command_timeout_s", positive=True)
    if "reanswer" in a:
        out["reanswer"] = _bool(a["reanswer"], f"{where}.reanswer")
    if "seed" in a:
        if team_level:
            raise SwarmFileError(f"{where}.seed: seeds are per UAV (under agents:), a team seed would repeat")
        out["seed"] = _int(a["seed"], f"{where}.seed", 0)
    return out


def _check_agent(settings: dict[str, Any], where: str) -> None:
    for key in ("command_timeout_s", "reanswer"):
        if settings["policy"] != "human" and key in settings:
            raise SwarmFileError(f"{where}.{key}: only for policy: human")
    if settings["policy"] != "actor":
        for key in (
            "policy_file",
            "actor_name",
            "live_weights",
            "explore",
            "tau_default",
            "flight",
            "mirror",
        ):
            if key in settings:
                raise SwarmFileError(
                    f"{where}.{key}: only for policy: actor (this UAV flies {settings['policy']})"
                )
    elif not settings.get("policy_file") and settings.get("live_weights") is False:
        raise SwarmFileError(f"{where}.policy_file: policy actor needs a policy_file or live_weights: true")


def load_swarm_file(path: str | os.PathLike[str]) -> SwarmConfig:
    """Read and validate a swarm file (yaml.safe_load: no objects are built from the file)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise SwarmFileError(f"{path}: cannot read the swarm file ({e.strerror})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise SwarmFileError(f"{path}: not valid YAML ({e})") from None
    try:
        return parse_swarm(data, p.resolve().parent, str(p))
    except SwarmFileError as e:
        raise SwarmFileError(f"{path}: {e}") from None


def shipped_swarm_file(name: str) -> Path:
    """config/NAME as installed (share/uav_duel_agents/config), else the source tree's copy."""
    try:
        from ament_index_python.packages import get_package_share_directory

        installed = Path(get_package_share_directory("uav_duel_agents")) / "config" / name
        if installed.exists():
            return installed
    except (ImportError, LookupError, ValueError):
        pass
    return Path(__file__).resolve().parents[2] / "config" / name  # the package folder


def default_swarm_file() -> Path:
    """config/swarm.yaml (the default swarm), as installed, else the source tree's copy."""
    return shipped_swarm_file("swarm.yaml")
