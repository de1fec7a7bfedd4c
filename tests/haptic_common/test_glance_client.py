"""The one execute_glance client (haptic_common.glance_client) against a scripted server in its
own process: BUSY retried until the glance runs (or said at once), a server that falls silent
is lost within the feedback limit and its goal cancelled, and the outcome classes."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest
from haptic_common.glance_client import (
    FEEDBACK_TIMEOUT,
    GlanceClient,
    GlanceLost,
    touched,
)
from haptic_msgs.action import ExecuteGlance

R = ExecuteGlance.Result
SERVER = Path(__file__).resolve().parents[1] / "nodes" / "scripted_glance_server.py"


def server(ros_graph, script: str) -> GlanceClient:
    ros_graph.start("scripted_glance_server", cmd=[sys.executable, str(SERVER), script])
    ros_graph.wait_for_nodes(["scripted_glance_server"])
    client = GlanceClient(ros_graph.node, spin=ros_graph.node)
    assert client.wait_for_server(20.0)
    return client


def test_busy_is_sent_again_until_the_glance_runs(ros_graph) -> None:
    client = server(ros_graph, "busy,busy,success")
    res = client.glance("zone_1", 0.1, 0.2, timeout=20.0)
    assert res.outcome == R.SUCCESS and res.message == "success 3" and touched(res)
    assert ros_graph.log("scripted_glance_server").count("GOAL ") == 3


def test_busy_within_busy_for_zero_is_answered_at_once(ros_graph) -> None:
    client = server(ros_graph, "busy,error")
    res = client.glance("zone_1", 0.0, 0.0, timeout=20.0, busy_for=0.0)
    assert res.outcome == R.BUSY and not touched(res)
    res = client.glance("zone_1", 0.0, 0.0, timeout=20.0, busy_for=0.0)
    assert res.outcome == R.ERROR and not touched(res)


def test_a_silent_server_is_lost_within_the_feedback_limit_and_its_goal_cancelled(
        ros_graph) -> None:
    client = server(ros_graph, "silent")
    t0 = time.monotonic()
    with pytest.raises(GlanceLost, match="no feedback from 'execute_glance'"):
        client.glance("zone_1", 0.0, 0.0, timeout=60.0)
    took = time.monotonic() - t0
    assert FEEDBACK_TIMEOUT <= took < 10.0  # not the 60 s timeout
    ros_graph.spin_until(lambda: "CANCELED 1" in ros_graph.log("scripted_glance_server"), 10,
                         "the lost goal's cancel at the server")
