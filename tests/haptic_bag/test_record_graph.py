"""`haptic_launch glance --record`: a real graph session, glances included, in a bag others read."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from haptic_bringup.processes import resolve_executable, spawn, stop
from haptic_msgs.action import ExecuteGlance
from haptic_msgs.msg import GlanceState
from haptic_msgs.srv import PlaceObject
from test_record_play import read_all, read_mcap

R = ExecuteGlance.Result


def test_a_recorded_glance_session_decodes_everywhere_and_matches_the_live_graph(
        ros_graph, tmp_path: Path) -> None:
    g = ros_graph
    log = (tmp_path / "launch.log").open("w")
    launch = spawn([str(resolve_executable("haptic_bringup", "haptic_launch")), "glance",
                    "--domain-id", str(g.domain_id), "--record", str(tmp_path / "bags")],
                   env=g.env, stdout=log)
    try:
        live: list[GlanceState] = []
        g.node.create_subscription(GlanceState, "glance/state", live.append, 50)

        def recorder_listens() -> bool:  # the recorder picks topics up as they appear
            return all(any(i.node_name == "bag_recorder"
                           for i in g.node.get_subscriptions_info_by_topic(t))
                       for t in ("/glance/state", "/execute_glance/_action/feedback",
                                 "/tactile/image"))
        place = g.client(PlaceObject, "sim/place_object", timeout=40)
        assert g.call(place, PlaceObject.Request(object="cuboid", zone="zone_1")).success
        glance = g.action_client(ExecuteGlance, "execute_glance", timeout=40)
        g.spin_until(recorder_listens, 20, "the recorder to subscribe to the glance topics")
        result = g.run_action(glance, ExecuteGlance.Goal(zone="zone_1", x=0.0, phi=0.0),
                              timeout=60)[0]
        assert result.outcome == R.SUCCESS, result.message
        g.spin_until(lambda: any(m.state == GlanceState.DONE for m in live), 10, "DONE state")
    finally:
        stop([launch], grace_s=20)
        log.close()
    out = (tmp_path / "launch.log").read_text()
    assert launch.returncode == 0, out[-3000:]
    bags = [line.split(" ", 1)[1] for line in out.splitlines() if line.startswith("BAG ")]
    assert len(bags) == 1, out[-3000:]
    bag = Path(bags[0])
    assert bag.parent == tmp_path / "bags" and bag.name.startswith("glance_")

    data = read_all(bag)  # rosbags: every message of every topic decodes
    for topic in ("/joint_states", "/ft_sensor/wrench", "/tactile/image", "/glance/state",
                  "/execute_glance/_action/feedback", "/execute_glance/_action/status",
                  "/joint_impedance_command", "/contact_events", "/clock"):
        assert data[topic], f"{topic} missing from {sorted(data)}"
    recorded = [(m.glance_id, m.state, m.outcome) for m in data["/glance/state"]]
    assert [(m.glance_id, m.state, m.outcome) for m in live] == recorded
    assert recorded[-1][1:] == (GlanceState.DONE, R.SUCCESS)
    peak = max(np.frombuffer(m.data.tobytes(), "<f4").max() for m in data["/tactile/image"])
    assert peak >= 0.25, "the pressure image of the glance's contact is in the bag"

    mcap = read_mcap(sorted(bag.glob("*.mcap")))  # and so does everything with mcap-ros2
    assert {t: len(v) for t, v in mcap.items()} == {t: len(v) for t, v in data.items()}
    phases = {m.feedback.phase_name for m in data["/execute_glance/_action/feedback"]}
    assert {"TO_POS", "GO_DOWN"} <= phases
