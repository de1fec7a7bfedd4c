"""graph_monitor (our stand-in for `ros2 node/topic/service list`) sees a real peer."""

import sys
from pathlib import Path

NODES = Path(__file__).resolve().parents[1] / "nodes"


def test_graph_monitor_lists_a_peer_node_topic_and_service(ros_graph):
    server = [sys.executable, str(NODES / "echo_glance_server.py")]
    ros_graph.start("echo_glance_server", cmd=server)
    monitor = ros_graph.start(
        "graph_monitor", "haptic_bringup", "graph_monitor",
        parameters={"settle_time": 2.0, "duration": 2.5},
    )
    assert monitor.wait(timeout=30) == 0
    log = ros_graph.log("graph_monitor")
    assert "  /echo_glance_server" in log
    assert "  /contact_events [haptic_msgs/msg/ContactEvent]" in log
    assert "  /execute_glance [haptic_msgs/action/ExecuteGlance]" in log.split("actions (")[1]
    assert "/_action/" not in log
