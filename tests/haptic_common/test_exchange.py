"""Two real nodes in separate processes exchange a haptic_msgs message and an action goal."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from action_msgs.msg import GoalStatus
from haptic_msgs.action import ExecuteGlance
from haptic_msgs.msg import ContactEvent

NODES = Path(__file__).resolve().parents[1] / "nodes"
SERVER = [sys.executable, str(NODES / "echo_glance_server.py")]


def test_harness_node_talks_to_a_server_process(ros_graph):
    ros_graph.start("echo_glance_server", cmd=SERVER)
    ros_graph.wait_for_nodes(["echo_glance_server"])
    events: list[ContactEvent] = []
    ros_graph.node.create_subscription(ContactEvent, "contact_events", events.append, 10)
    client = ros_graph.action_client(ExecuteGlance, "execute_glance")
    ros_graph.spin_until(
        lambda: ros_graph.node.count_publishers("contact_events") > 0, 10, "event publisher"
    )

    feedback: list = []
    res, status = ros_graph.run_action(client, ExecuteGlance.Goal(zone="zone_2", x=-0.75, phi=0.3),
                                       feedback=lambda m: feedback.append(m.feedback))
    ros_graph.spin_until(lambda: len(events) == 1 and feedback, 10, "the event and feedback")

    assert status == GoalStatus.STATUS_SUCCEEDED and res.outcome == ExecuteGlance.Result.SUCCESS
    assert [f.tactile_max for f in feedback] == [-0.75]
    assert res.message == "zone_2 -0.75 0.3"
    image = np.frombuffer(bytes(res.pressure.data), dtype=np.float32).reshape(16, 16)
    assert np.all(image == np.float32(-0.75))
    assert events[0].type == ContactEvent.TACTILE and events[0].value == 0.3
    assert events[0].source == "echo_glance_server"


def test_two_node_processes_exchange_through_the_launcher(tmp_path, ros_graph):
    graph = tmp_path / "pair.yaml"
    graph.write_text(
        "description: two peers\n"
        "nodes:\n"
        f"  - {{name: echo_glance_server, cmd: [{SERVER[0]}, {SERVER[1]}]}}\n"
        f"  - {{name: glance_caller, cmd: [{sys.executable}, {NODES / 'glance_caller.py'}],"
        " on_exit: shutdown}\n"
    )
    out = subprocess.run(
        ["haptic_launch", str(graph), "--domain-id", str(ros_graph.domain_id)],
        capture_output=True, text=True, timeout=60,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    line = next(
        ln for ln in out.stdout.splitlines() if ln.startswith("[glance_caller") and "{" in ln
    )
    result = json.loads(line[line.index("{"):])
    assert result == {
        "outcome": ExecuteGlance.Result.SUCCESS,
        "message": "zone_1 0.25 -0.5",
        "image_mean": 0.25,
        "event_type": ContactEvent.TACTILE,
        "event_value": -0.5,
        "event_source": "echo_glance_server",
        "feedback": [0.25],
    }
