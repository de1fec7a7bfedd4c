"""Launch any haptic-glance graph file with apt ROS 2 (`ros2 launch haptic_bringup graph.launch.py
graph:=demo driver:=mock`). It reads the same graphs/*.yaml as `haptic_launch`, so the two
cannot drift; `driver` is haptic_launch's --driver (graph, sim, mock, external), `emulate:=true`
its --emulate, `record:=DIR` its --record (a bag DIR/<graph>_<date-time>; `ros2 bag record`
works as well here)."""

import os
from pathlib import Path

from haptic_bag.recorder import default_bag_name
from haptic_bringup.emulation import with_emulator
from haptic_bringup.graph_spec import load_graph, select_driver, with_recorder
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context):
    graph = select_driver(load_graph(LaunchConfiguration("graph").perform(context)),
                          LaunchConfiguration("driver").perform(context))
    if LaunchConfiguration("emulate").perform(context).lower() in ("true", "1"):
        graph = with_emulator(graph, int(os.environ.get("ROS_DOMAIN_ID", "0")))
    record = LaunchConfiguration("record").perform(context)
    if record:
        graph = with_recorder(graph, Path(record).absolute()
                              / default_bag_name(prefix=graph.path.stem))
    actions = []
    for spec in graph.nodes:
        if spec.cmd:
            raise RuntimeError(f"node '{spec.name}': ros2 launch runs package nodes only")
        node = Node(
            package=spec.package,
            executable=spec.executable,
            name=spec.name,
            arguments=list(spec.args),
            parameters=[str(p) for p in spec.params]
            + ([spec.parameters] if spec.parameters else []),
            remappings=list(spec.remappings.items()),
            additional_env=spec.env,
            output="screen",
            emulate_tty=True,
        )
        actions.append(node)
        # fail: the whole graph goes down when it exits; shutdown: same, by design; done: only
        # when it fails (a clean exit is its job done).
        def on_exit(event, _context, done=spec.on_exit == "done"):
            if done and event.returncode == 0:
                return None
            return [EmitEvent(event=Shutdown())]

        actions.append(RegisterEventHandler(OnProcessExit(target_action=node, on_exit=on_exit)))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [
            DeclareLaunchArgument("graph", default_value="demo", description="graph name or path"),
            DeclareLaunchArgument("driver", default_value="graph",
                                  description="graph | sim | mock | external"),
            DeclareLaunchArgument("emulate", default_value="false",
                                  description="the real drivers against the emulators"),
            DeclareLaunchArgument("record", default_value="",
                                  description="record the session to a bag in this directory"),
            OpaqueFunction(function=_nodes),
        ]
    )
