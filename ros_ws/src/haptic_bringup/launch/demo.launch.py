"""`ros2 launch haptic_bringup demo.launch.py`: the demo graph (graphs/demo.yaml)."""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource


def generate_launch_description() -> LaunchDescription:
    graph_launch = str(Path(__file__).with_name("graph.launch.py"))
    return LaunchDescription(
        [
            IncludeLaunchDescription(
                PythonLaunchDescriptionSource(graph_launch),
                launch_arguments={"graph": "demo"}.items(),
            )
        ]
    )
