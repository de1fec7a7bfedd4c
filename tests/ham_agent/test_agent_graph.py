"""The agent online: sim (lockstep) + controllers + glance controller + ham_agent as processes;
identify_object runs the shipped HAM's glances through the graph."""

from __future__ import annotations

import math

import pytest
from action_msgs.msg import GoalStatus
from ham_learning.paths import default_models_dir
from haptic_bringup.graph_spec import share_dir
from haptic_msgs.action import ExecuteGlance, IdentifyObject
from haptic_msgs.msg import ObjectBelief
from haptic_msgs.srv import PlaceObject

MODELS = default_models_dir()
pytestmark = pytest.mark.skipif(not (MODELS / "ham_g02.pt").is_file(),
                                reason="no shipped models (make models)")


def _share(pkg: str, rel: str) -> str:
    return str(share_dir(pkg) / rel)


@pytest.fixture
def agent(ros_graph):
    g = ros_graph
    g.start_glance_stack()
    g.start("ham_agent", "ham_agent", "ham_agent_node",
            params=[_share("ham_agent", "config/ham_agent.yaml")])
    return g


def test_identify_object_runs_the_models_glances_through_the_graph(agent) -> None:
    g = agent
    beliefs: list[ObjectBelief] = []
    g.node.create_subscription(ObjectBelief, "ham/belief", beliefs.append, 10)
    place = g.client(PlaceObject, "sim/place_object", timeout=30)
    ident = g.action_client(IdentifyObject, "identify_object", timeout=30)
    assert g.call(place, PlaceObject.Request(object="cuboid", zone="zone_1")).success
    feedback: list = []
    res, status = g.run_action(ident, IdentifyObject.Goal(zone="zone_1", num_glances=2),
                               timeout=120, feedback=lambda m: feedback.append(m.feedback))
    assert res.success and status == GoalStatus.STATUS_SUCCEEDED, res.message
    assert list(res.class_names) == ["cuboid", "prism", "half_cylinder", "house"]
    assert res.label == "cuboid" and math.isclose(sum(res.probabilities), 1, abs_tol=1e-4)
    assert [f.glances_done for f in feedback] == [1, 2]
    assert list(feedback[-1].probabilities) == pytest.approx(list(res.probabilities))
    assert len(res.x) == len(res.phi) == len(res.outcomes) == 2
    assert all(-1 <= x <= 1 for x in res.x) and all(abs(p) <= 0.3 * math.pi for p in res.phi)
    r = ExecuteGlance.Result
    assert all(o <= r.TIMEOUT or o == r.STALLED for o in res.outcomes)  # each one a touch
    g.spin_until(lambda: len(beliefs) >= 2, 10, "two belief updates")
    assert [b.glances_done for b in beliefs[-2:]] == [1, 2]
    assert list(beliefs[-1].probabilities) == pytest.approx(list(res.probabilities))
    # greedy policy: the first pose depends on the model alone, the second on what it felt
    # (the arm starts from where the last glance left it: nearly the same image, but a capture
    # one lockstep tick apart can move the second pose by a tenth of the zone)
    again, _ = g.run_action(ident, IdentifyObject.Goal(zone="zone_1", num_glances=2),
                            timeout=120)
    assert again.x[0] == res.x[0] and again.phi[0] == res.phi[0]
    assert again.success and again.label == res.label


def test_a_cancelled_identification_stops_after_the_current_glance(agent) -> None:
    g = agent
    place = g.client(PlaceObject, "sim/place_object", timeout=30)
    ident = g.action_client(IdentifyObject, "identify_object", timeout=30)
    assert g.call(place, PlaceObject.Request(object="house", zone="zone_1")).success
    feedback: list = []
    handle = g.send_goal(ident, IdentifyObject.Goal(zone="zone_1", num_glances=4),
                         feedback=lambda m: feedback.append(m.feedback))
    g.spin_until(lambda: len(feedback) >= 1, 60, "the first glance's belief")
    g.spin_until(handle.cancel_goal_async().done, 10, "the cancel answer")
    res, status = g.result(handle, 60)
    assert status == GoalStatus.STATUS_CANCELED and not res.success
    assert 1 <= len(res.x) < 4 and "cancelled after" in res.message
    assert len(res.probabilities) == 4 and res.label in res.class_names


def test_an_identification_stops_when_sure(agent) -> None:
    g = agent
    place = g.client(PlaceObject, "sim/place_object", timeout=30)
    ident = g.action_client(IdentifyObject, "identify_object", timeout=30)
    assert g.call(place, PlaceObject.Request(object="cuboid", zone="zone_1")).success
    res, status = g.run_action(ident, IdentifyObject.Goal(zone="zone_1", num_glances=5,
                                                          confidence=0.9), timeout=120)
    assert res.success and status == GoalStatus.STATUS_SUCCEEDED, res.message
    assert res.label == "cuboid" and max(res.probabilities) >= 0.9
    assert 1 <= len(res.x) < 5 and "of 5 (sure: p >= 0.9)" in res.message
    for bad in (1.5, -0.1, float("nan")):
        res, status = g.run_action(ident, IdentifyObject.Goal(zone="zone_1", num_glances=5,
                                                              confidence=bad), timeout=60)
        assert not res.success and "confidence must be in [0, 1]" in res.message
        assert status == GoalStatus.STATUS_ABORTED and len(res.x) == 0


def test_bad_requests_fail_clearly(agent) -> None:
    ident = agent.action_client(IdentifyObject, "identify_object", timeout=30)
    res, status = agent.run_action(ident, IdentifyObject.Goal(zone="zone_9", num_glances=1),
                                   timeout=60)
    assert not res.success and "unknown zone" in res.message
    assert status == GoalStatus.STATUS_ABORTED
    res, _ = agent.run_action(ident, IdentifyObject.Goal(zone="zone_1", num_glances=42),
                              timeout=60)
    assert not res.success and "no checkpoint" in res.message
