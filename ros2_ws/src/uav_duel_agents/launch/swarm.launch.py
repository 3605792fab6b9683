"""`ros2 launch uav_duel_agents swarm.launch.py swarm_file:=FILE.yaml` on a full ROS 2 install.

The nodes come from uav_duel_agents.swarm.parse_swarm, the very function behind `ros2 run uav_duel_agents
swarm FILE.yaml`, so that the launch file and the swarm runner read the swarm file the same way. launch and
launch_ros are imported inside generate_launch_description only: the pip ROS wheels do not ship them, and
the rest of the package (and its tests) must import without them.

Behaviour as in the swarm runner: launch ends when every arena has finished its episodes; with
`on_failure: stop` any other node that exits also ends the launch. Keys as in the swarm runner
(uav_duel_agents.swarm.make_keys): a fresh key set per launch in `keys_dir:=DIR` (default: a new temporary
directory, owner-only), each node's own keyring in its UAV_DUEL_KEYRING; `insecure:=true` makes none.
Not tested here (the pip wheels have no launch): the swarm runner is the tested path.
"""

from __future__ import annotations

from typing import Any


def generate_launch_description() -> Any:
    import atexit
    import shutil
    import tempfile

    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler
    from launch.event_handlers import OnProcessExit
    from launch.events import Shutdown
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    from uav_duel_agents.swarm import default_swarm_file, load_swarm_file, make_keys
    from uav_duel_sim.auth import INSECURE_ENV, KEYRING_ENV

    def setup(context: Any) -> list[Any]:
        config = load_swarm_file(LaunchConfiguration("swarm_file").perform(context))
        actions: list[Any] = []
        rings: dict[str, Any] = {}
        insecure = LaunchConfiguration("insecure").perform(context).lower() in ("true", "1", "yes")
        if insecure:
            actions.append(
                LogInfo(msg="[swarm] INSECURE: no keys, nothing is authenticated (docs/faults.md)")
            )
        else:
            keys_dir = LaunchConfiguration("keys_dir").perform(context)
            if not keys_dir:  # a temporary one (owner-only), removed when the launch exits, as the runner's
                keys_dir = tempfile.mkdtemp(prefix="uav_duel_keys-")
                atexit.register(shutil.rmtree, keys_dir, True)
            rings = make_keys(config, keys_dir)
            actions.append(LogInfo(msg=f"[swarm] keys of this run: {keys_dir}"))
        arenas: list[Any] = []
        finished: set[int] = set()
        for spec in config.processes:
            respawn = config.on_failure == "restart" and spec.role == "agent"  # as the runner's restart
            extra = (
                {"respawn": True, "respawn_delay": config.restart_delay_s,
                 "respawn_max_retries": config.restart_limit}
                if respawn
                else {}
            )  # fmt: skip
            node = Node(
                **extra,
                package=spec.package,
                executable=spec.executable,
                name=spec.node_name,
                namespace=spec.namespace or None,
                parameters=[dict(spec.params)],
                output="screen",
                emulate_tty=False,
                # require_auth (fail closed) is off only where this launch was told insecure:=true
                additional_env={KEYRING_ENV: str(rings[spec.name]), INSECURE_ENV: "0"}
                if spec.name in rings
                else {INSECURE_ENV: "1" if insecure else "0"},
            )
            actions.append(node)
            if spec.role == "arena":
                arenas.append(node)
            elif config.on_failure in ("stop", "restart") and not respawn:
                actions.append(
                    RegisterEventHandler(
                        OnProcessExit(
                            target_action=node,
                            on_exit=[
                                LogInfo(msg=f"[swarm] {spec.name} exited: stopping (on_failure: stop)"),
                                EmitEvent(event=Shutdown(reason=f"{spec.name} exited")),
                            ],
                        )
                    )
                )

        def arena_done(event: Any, _context: Any) -> list[Any]:
            finished.add(id(event.action))
            if event.returncode != 0 and config.on_failure != "continue":
                return [EmitEvent(event=Shutdown(reason=f"an arena exited with code {event.returncode}"))]
            if len(finished) == len(arenas):
                return [EmitEvent(event=Shutdown(reason="every arena has finished"))]
            return []

        for node in arenas:
            actions.append(RegisterEventHandler(OnProcessExit(target_action=node, on_exit=arena_done)))
        return actions

    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "swarm_file", default_value=str(default_swarm_file()), description="the YAML swarm file"
            ),
            DeclareLaunchArgument(
                "keys_dir", default_value="", description="this run's keys (default: temp)"
            ),
            DeclareLaunchArgument("insecure", default_value="false", description="true: make no keys"),
            OpaqueFunction(function=setup),
        ]
    )
