"""RobotStack as a plain object (what each Ray actor holds): its graph in a leased domain,
place and glance through it, a clean stop that frees the domain and ends the graph."""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from haptic_bringup.processes import LOCK_DIR
from haptic_bringup.robot_stack import RobotStack
from haptic_msgs.action import ExecuteGlance


def test_a_stack_places_glances_and_stops(tmp_path: Path) -> None:
    stack = RobotStack("glance", str(tmp_path), "plain")
    try:
        info = stack.info()
        assert 1 <= info["domain_id"] <= 232 and info["graph_log"].endswith("plain_graph.log")
        stack.place("cuboid", "zone_1")
        g = stack.glance("zone_1", 0.0, 0.0)
        # the level pad on the cuboid's flat 10 cm top: a full contact
        assert g["outcome"] == ExecuteGlance.Result.SUCCESS, g["message"]
        assert max(map(max, g["pressure"])) >= 0.25 and stack.glances_done() == 1
        stack.place("house", "zone_1", dx=0.01, dyaw=0.05)  # offsets: placed again later
        assert stack.collector.placed is None
    finally:
        stack.stop()
    assert stack.graph.poll() is not None  # the graph is gone
    fd = os.open(LOCK_DIR / f"{info['domain_id']}.lock", os.O_RDWR)
    try:  # and its domain is free: the lease's lock can be taken at once
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    finally:
        os.close(fd)
