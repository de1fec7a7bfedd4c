"""`graph_monitor`: print the discovered ROS graph (nodes, topics, services).

There is no `ros2 node list` / `ros2 topic list` with PyPI wheels; this node stands in for them.
It waits `settle_time` s for discovery, prints the graph, and exits 0 after `duration` s
(0 = keep printing every `period` s until stopped).
"""

from __future__ import annotations

import sys

import rclpy
from rclpy.action import get_action_names_and_types
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

# Services every rclpy node offers; listing them for each node would bury the real ones.
_NODE_INFRA_SERVICES = frozenset({
    "describe_parameters", "get_parameters", "get_parameter_types", "list_parameters",
    "set_parameters", "set_parameters_atomically", "get_type_description",
})


class GraphMonitor(Node):
    """Prints the graph it can see; everything in it is plain rclpy graph introspection."""

    def __init__(self) -> None:
        super().__init__("graph_monitor")
        self.settle_time = float(self.declare_parameter("settle_time", 2.0).value)
        self.duration = float(self.declare_parameter("duration", 0.0).value)
        self.period = float(self.declare_parameter("period", 5.0).value)
        if self.settle_time < 0 or self.duration < 0 or self.period <= 0:
            raise ValueError("settle_time and duration must be >= 0 and period > 0")
        self.done = False
        self._start = self.get_clock().now()
        self._timer = self.create_timer(self.settle_time, self._first_report)

    def _first_report(self) -> None:
        self._timer.cancel()
        self.report()
        if self.duration > 0:
            self.create_timer(max(self.duration - self.settle_time, 0.0) + 1e-3, self._finish)
        else:
            self.create_timer(self.period, self.report)

    def _finish(self) -> None:
        self.report()
        self.done = True

    def describe(self) -> str:
        """The graph as text, sorted, without this node's own entries."""
        me = self.get_fully_qualified_name()
        nodes = sorted(
            f"{ns.rstrip('/')}/{name}" for name, ns in self.get_node_names_and_namespaces()
        )
        lines = [f"nodes ({len(nodes) - 1}):"]
        lines += [f"  {n}" for n in nodes if n != me]
        topics = [
            (name, types)
            for name, types in self.get_topic_names_and_types()
            if name not in ("/rosout", "/parameter_events") and "/_action/" not in name
        ]
        lines.append(f"topics ({len(topics)}):")
        lines += [f"  {name} [{', '.join(types)}]" for name, types in sorted(topics)]
        services = [
            (name, types)
            for name, types in self.get_service_names_and_types()
            if name.rsplit("/", 1)[-1] not in _NODE_INFRA_SERVICES and "/_action/" not in name
        ]
        lines.append(f"services ({len(services)}):")
        lines += [f"  {name} [{', '.join(types)}]" for name, types in sorted(services)]
        actions = get_action_names_and_types(self)
        lines.append(f"actions ({len(actions)}):")
        lines += [f"  {name} [{', '.join(types)}]" for name, types in sorted(actions)]
        return "\n".join(lines)

    def report(self) -> None:
        print(self.describe(), flush=True)


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    try:
        node = GraphMonitor()
        while rclpy.ok() and not node.done:
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
