"""The mock driver: its sensor model replays the dataset where a glance would feel it, and the
unchanged controllers, glance controller and agent identify an object through it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from ham_learning.paths import default_models_dir
from haptic_bringup.graph_spec import share_dir
from haptic_common.zones import ZoneConfig, zone_sensor_pose
from haptic_dataset.dataset import load_dataset
from haptic_dataset.paths import default_dataset_path
from haptic_description.kinematics import Kinematics
from haptic_description.robot import default_robot
from haptic_drivers.mock_robot import MockRobot
from haptic_msgs.action import ExecuteGlance, IdentifyObject
from haptic_msgs.srv import PlaceObject

R = ExecuteGlance.Result


@pytest.fixture(scope="module")
def mock() -> tuple[MockRobot, Kinematics]:
    kin = Kinematics.from_description()
    ds = load_dataset(default_dataset_path())
    return MockRobot(ds, ZoneConfig.load().zones, kin.fk_matrix, default_robot().home), kin


def put_pad(robot: MockRobot, kin: Kinematics, x: float, phi: float, h: float) -> None:
    q, ok = kin.ik_matrix(zone_sensor_pose(robot.zones[robot.zone], x, phi, h), robot.q)
    assert ok
    robot.q = q


def test_a_recorded_success_is_felt_at_its_event_height(mock) -> None:
    robot, kin = mock
    ds = robot.ds
    o, ix, ip = 0, 20, 20  # cuboid, x = 0, phi = 0: a recorded SUCCESS
    assert ds.outcome[o, ix, ip] == 0
    h_e = ds.sensor_pose[o, ix, ip, 2] - robot.zones[robot.zone].origin[2]
    robot.place("cuboid", robot.zone)
    put_pad(robot, kin, ds.x[ix], ds.phi[ip], h_e + 0.005)
    f_free, _, img = robot.sensors()
    assert img.max() == 0.0 and np.linalg.norm(f_free) == pytest.approx(3.8)
    put_pad(robot, kin, ds.x[ix], ds.phi[ip], h_e - 0.001)
    f, _, img = robot.sensors()
    np.testing.assert_array_equal(img, ds.pressure[o, ix, ip])
    assert np.linalg.norm(f - f_free) == pytest.approx(2.5, abs=0.01)  # 2 N + 500 N/m * 1 mm
    robot.place(None, robot.zone)  # an empty zone feels nothing
    assert robot.sensors()[2].max() == 0.0


def test_a_recorded_failure_pushes_back_without_an_image(mock) -> None:
    robot, kin = mock
    ds = robot.ds
    o = 1  # prism
    fails = np.argwhere(ds.outcome[o] == 1)  # HIGH_FORCE entries
    ix, ip = fails[len(fails) // 2]
    robot.place("prism", robot.zone)
    put_pad(robot, kin, ds.x[ix], ds.phi[ip], 0.02)
    f, _, img = robot.sensors()
    assert img.max() == 0.0 and np.linalg.norm(f) > 3.8 + 15.0  # past the glance's force stop


def test_bad_placements_are_refused(mock) -> None:
    robot, _ = mock
    with pytest.raises(ValueError, match="zone"):
        robot.place("cuboid", "zone_2")
    with pytest.raises(ValueError, match="unknown object"):
        robot.place("teapot", robot.zone)


def start_stack(g) -> None:
    """The mock driver under the unchanged controllers, glance controller and agent."""
    g.start("mock_driver", "haptic_drivers", "mock_driver",
            params=[share_dir("haptic_drivers") / "config/mock_driver.yaml"])
    for name, pkg, exe, cfg in (
            ("cartesian_impedance_controller", "haptic_glance_controller",
             "cartesian_controller_node", "config/cartesian_impedance_controller.yaml"),
            ("glance_controller", "haptic_glance_controller", "glance_node",
             "config/glance_controller.yaml"),
            ("ham_agent", "ham_agent", "ham_agent_node", "config/ham_agent.yaml")):
        g.start(name, pkg, exe, params=[share_dir(pkg) / cfg])


@pytest.mark.skipif(not (default_models_dir() / "ham_g02.pt").is_file(), reason="no models")
def test_the_unchanged_nodes_identify_objects_through_the_mock_driver(ros_graph) -> None:
    g = ros_graph
    start_stack(g)
    place = g.client(PlaceObject, "sim/place_object", timeout=30)
    ident = g.action_client(IdentifyObject, "identify_object", timeout=30)
    for obj in ("cuboid", "house"):
        assert g.call(place, PlaceObject.Request(object=obj, zone="zone_1")).success
        res, status = g.run_action(ident, IdentifyObject.Goal(zone="zone_1", num_glances=4),
                                   timeout=120)
        assert status == GoalStatus.STATUS_SUCCEEDED and res.success, res.message
        assert res.label == obj, res.message
        assert all(o <= R.TIMEOUT or o == R.STALLED for o in res.outcomes)
        assert len(res.x) == 4
        assert max(res.probabilities) > 0.5 and math.isclose(sum(res.probabilities), 1,
                                                             abs_tol=1e-4)


@pytest.mark.skipif(not (default_models_dir() / "ham_g04.pt").is_file(), reason="no models")
def test_operator_mode_asks_a_person_to_place_the_object(ros_graph) -> None:
    """identify_cli --operator (a real robot has no sim/place_object): it asks, the operator
    places the object (here through the mock's own service) and confirms, it identifies."""
    import subprocess

    from haptic_bringup.processes import resolve_executable
    from std_srvs.srv import Trigger

    g = ros_graph
    start_stack(g)
    cli = subprocess.Popen([str(resolve_executable("ham_agent", "identify_cli")), "--operator",
                            "--objects", "house", "--glances", "4"], env=g.env,
                           stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, text=True)
    try:
        confirm = g.client(Trigger, "operator/confirm", timeout=60)
        place = g.client(PlaceObject, "sim/place_object", timeout=30)
        assert g.call(place, PlaceObject.Request(object="house", zone="zone_1")).success
        assert g.call(confirm, Trigger.Request()).success
        out, _ = cli.communicate(timeout=120)
    finally:
        cli.kill()
    assert cli.returncode == 0, out
    assert "OPERATOR: place the house in zone_1" in out
    assert "house: identified as house" in out and "1/1 right" in out
