"""haptic_sim's node as a real process: topics, the robot's impedance loop, contact, services."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import WrenchStamped
from haptic_bringup.graph_harness import RosGraph
from haptic_bringup.graph_spec import share_dir
from haptic_common.messages import msg_to_image, to_seconds
from haptic_common.zones import zone_sensor_pose
from haptic_description.kinematics import Kinematics
from haptic_msgs.msg import JointImpedanceCommand
from haptic_msgs.srv import GetSimInfo, PlaceObject, ResetSim
from haptic_sim.simulator import HapticSimulator
from haptic_sim.world import WorldConfig
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState

CONFIG = WorldConfig.load()
SIM_PARAMS = yaml.safe_load(
    (share_dir("haptic_sim") / "config" / "sim.yaml").read_text())["haptic_sim"]["ros__parameters"]
STATE_PERIOD = 1.0 / SIM_PARAMS["state_rate"]  # s of sim time per lockstep command
MAX_STEP = CONFIG.robot_config.robot["max_command_step"]  # rad: a larger jump is rejected
STEP = 0.2 * MAX_STEP  # rad per command of the tests' ramps: 4 in a row may be lost
KIN = Kinematics.from_description()


class SimPeer:
    """The test's view of a running sim_node: latest messages, commands, service calls."""

    def __init__(self, ros_graph, **parameters) -> None:
        self.g = ros_graph
        # Paced (default 2x real time): the test's own wall-clock latencies, longer on a loaded
        # machine, must stay small in sim time, or "wait 2 s of sim time" would end before a
        # command even arrived at a simulator running 50x faster than real time.
        parameters.setdefault("real_time_factor", 2.0)
        ros_graph.start("haptic_sim", "haptic_sim", "sim_node", parameters=parameters)
        node = ros_graph.node
        self.latest: dict[str, object] = {}
        for topic, typ in (("joint_states", JointState), ("ft_sensor/wrench", WrenchStamped),
                           ("tactile/image", Image)):
            node.create_subscription(typ, topic, lambda m, t=topic: self.latest.__setitem__(t, m),
                                     qos_profile_sensor_data)
        self.last_cmd: JointImpedanceCommand | None = None
        self.clocks: list[float] = []
        node.create_subscription(Clock, "/clock", lambda m: self.clocks.append(to_seconds(m.clock)),
                                 10)
        self.cmd = node.create_publisher(JointImpedanceCommand, "joint_impedance_command", 10)
        self.place_client = ros_graph.client(PlaceObject, "sim/place_object")
        self.info_client = ros_graph.client(GetSimInfo, "sim/info")
        self.reset_client = ros_graph.client(ResetSim, "sim/reset")
        ros_graph.spin_until(lambda: len(self.latest) == 3 and self.cmd.get_subscription_count(),
                             20, "sim topics")
        self.hold()

    def hold(self) -> None:
        """Hold the measured pose until the sim has taken a command: the first messages after
        discovery can be lost, and a ramp missing its start would be a rejected jump."""
        hold = JointImpedanceCommand(name=CONFIG.joint_names(), position=self.q().tolist())
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            self.cmd.publish(hold)
            self.g.executor.spin_once(timeout_sec=0.01)

    def fresh(self) -> SimPeer:
        """As just started: home, at rest, no objects, the clock from 0 (sim/reset), nothing
        streamed; for the next test of a module that shares one sim."""
        self.last_cmd = None
        self.wait_sim(0.1)  # let the commands in flight drain
        before = self.now()
        assert self.g.call(self.reset_client, ResetSim.Request(clear_objects=True)).success
        self.g.spin_until(lambda: self.now() < before, 20, "the reset's clock")
        self.clocks.clear()
        self.hold()
        return self

    def now(self) -> float:
        return to_seconds(self.latest["joint_states"].header.stamp)

    def wait_sim(self, seconds: float) -> None:
        """Let `seconds` of sim time pass, streaming the last command like a controller does
        (a single message published right after discovery may reach a reader not matched yet)."""
        end = self.now() + seconds

        def done() -> bool:
            if self.last_cmd is not None:
                self.cmd.publish(self.last_cmd)
            return self.now() >= end

        self.g.spin_until(done, 60, f"{seconds} s of sim time")

    def command(self, q: np.ndarray, **kw) -> None:
        """Go to q in steps the driver contract accepts (<= STEP rad per command), as a
        controller's trajectory would."""
        start = np.array(self.last_cmd.position) if self.last_cmd is not None else self.q()
        n = max(1, math.ceil(np.abs(np.asarray(q) - start).max() / STEP))
        for k in range(1, n + 1):
            qk = start + (np.asarray(q) - start) * k / n
            self.last_cmd = JointImpedanceCommand(name=CONFIG.joint_names(),
                                                  position=[float(v) for v in qk], **kw)
            self.cmd.publish(self.last_cmd)
            self.g.executor.spin_once(timeout_sec=0.005)

    def q(self) -> np.ndarray:
        return np.array(self.latest["joint_states"].position)

    def place(self, obj: str, zone: str, dx=0.0, dy=0.0, dyaw=0.0) -> PlaceObject.Response:
        return self.g.call(self.place_client,
                           PlaceObject.Request(object=obj, zone=zone, dx=dx, dy=dy, dyaw=dyaw))

    def info(self) -> GetSimInfo.Response:
        return self.g.call(self.info_client, GetSimInfo.Request())

    def press(self, zone: str, x: float, phi: float, height: float) -> np.ndarray:
        """Move above (x, phi), then command the pad face to `height` above the zone; returns
        the tactile image once settled."""
        z = CONFIG.zones[zone]
        q = self.q()
        for h, settle in ((height + 0.03, 1.5), (height, 1.0)):
            q, ok = KIN.ik_matrix(zone_sensor_pose(z, x, phi, h), q)
            assert ok
            self.command(q)
            self.wait_sim(settle)
        return msg_to_image(self.latest["tactile/image"])


@pytest.fixture(scope="module")
def shared_sim(tmp_path_factory) -> SimPeer:
    """One sim_node for the tests that only need a running one (each starts from sim/reset)."""
    graph = RosGraph(tmp_path_factory.mktemp("sim_node") / "logs")
    try:
        yield SimPeer(graph)
    finally:
        graph.close()


@pytest.fixture
def sim(shared_sim: SimPeer) -> SimPeer:
    return shared_sim.fresh()


def test_free_space_wrench_is_the_tool_weight_and_clock_advances(sim):
    sim.wait_sim(0.5)
    w = sim.latest["ft_sensor/wrench"]
    force = np.array([w.wrench.force.x, w.wrench.force.y, w.wrench.force.z])
    weight = HapticSimulator().tool_weight()  # from the model's masses
    np.testing.assert_allclose(np.linalg.norm(force), weight, rtol=1e-3)
    assert force[2] == pytest.approx(-weight, rel=1e-3)  # pad face down: weight along -z
    assert w.header.frame_id == "ft_sensor"
    assert len(sim.clocks) > 10 and all(np.diff(sim.clocks) > 0)
    js = sim.latest["joint_states"]
    assert list(js.name) == CONFIG.joint_names() and len(js.effort) == 7


def test_holds_a_commanded_pose_within_1mm(sim):
    zone = CONFIG.zones["zone_1"]
    target = zone_sensor_pose(zone, 0.4, 0.2, 0.15)
    q, ok = KIN.ik_matrix(target, sim.q())
    assert ok
    sim.command(q)
    sim.wait_sim(2.0)
    pos, _ = KIN.fk(sim.q())
    assert np.linalg.norm(pos - target[:3, 3]) < 1e-3


@pytest.mark.parametrize(
    ("obj", "x", "phi", "depth", "check"),
    [
        ("cuboid", 0.0, 0.0, 0.002, "full"),
        ("cuboid", 0.5, 0.2 * math.pi, 0.004, "line"),
        ("half_cylinder", 0.0, 0.0, 0.002, "band"),
    ],
)
def test_pressing_objects_gives_the_expected_images(sim, obj, x, phi, depth, check):
    assert sim.place(obj, "zone_1").success
    # pad face centre `depth` below the top (for the line: x = 0.5 is the cuboid's edge, 5 cm)
    img = sim.press("zone_1", x, phi, CONFIG.objects[obj].height - depth)
    active = img > 0.05
    rows, cols = np.nonzero(active)
    if check == "full":
        assert active.mean() > 0.9, img
    elif check == "line":  # a straight line along the pad's y axis (rows), one or two columns
        assert 0 < active.mean() < 0.3, img
        assert len(set(rows.tolist())) >= 12 and len(set(cols.tolist())) <= 4, img
    else:  # a band along the cylinder axis (rows) around the centre columns
        assert 0.1 < active.mean() < 0.8, img
        assert len(set(rows.tolist())) >= 14 and cols.min() > 0 and cols.max() < 15, img


def test_place_and_info_services(sim):
    res = sim.place("house", "zone_2", dx=0.01, dy=-0.02, dyaw=0.1)
    assert res.success, res.message
    info = sim.info()
    assert set(info.objects) == {"cuboid", "prism", "half_cylinder", "house"}
    assert info.zones == ["zone_1", "zone_2"]
    assert dict(zip(info.zones, info.placed, strict=True)) == {"zone_1": "", "zone_2": "house"}
    assert info.timestep == pytest.approx(0.001) and len(info.joint_names) == 7
    assert info.zone_frames[0].header.frame_id == "world"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("pyramid", "zone_1"), "unknown object"),
        (("cuboid", "zone_9"), "unknown zone"),
        (("cuboid", "zone_1", math.nan), "finite"),
        (("cuboid", "zone_1", 0.0, 0.0, math.inf), "finite"),
    ],
)
def test_bad_placements_get_a_clear_error_and_change_nothing(sim, args, message):
    assert sim.place("prism", "zone_1").success
    before = list(sim.info().placed)
    res = sim.place(*args)
    assert not res.success and message in res.message
    assert list(sim.info().placed) == before


def test_bad_joint_commands_are_refused_and_the_last_one_held(sim):
    zone = CONFIG.zones["zone_2"]
    target = zone_sensor_pose(zone, -0.3, 0.0, 0.12)
    q, ok = KIN.ik_matrix(target, sim.q())
    assert ok
    sim.command(q)
    sim.wait_sim(1.5)
    bad = q.copy()
    bad[3] = math.nan
    sim.last_cmd = None  # from here on only bad commands reach the sim
    for cmd in (JointImpedanceCommand(position=bad.tolist()),
                JointImpedanceCommand(position=q[:6].tolist()),
                JointImpedanceCommand(name=["a"] * 7, position=[0.0] * 7),
                JointImpedanceCommand(position=q.tolist(), stiffness=[-1.0] * 7),
                JointImpedanceCommand(position=(q + 2 * MAX_STEP * np.eye(7)[1]).tolist()),
                JointImpedanceCommand(position=np.r_[q[:6], 10.0].tolist())):  # out of range
        sim.cmd.publish(cmd)
    sim.wait_sim(1.0)
    pos, _ = KIN.fk(sim.q())
    assert np.linalg.norm(pos - target[:3, 3]) < 1e-3
    log = sim.g.log("haptic_sim")
    assert "rejected joint command" in log


def test_reset_returns_home_and_can_clear_objects(sim):
    assert sim.place("cuboid", "zone_1").success
    q, _ = KIN.ik_matrix(zone_sensor_pose(CONFIG.zones["zone_1"], 0.0, 0.0, 0.15), sim.q())
    sim.command(q)
    sim.wait_sim(1.0)
    sim.last_cmd = None  # stop streaming (and let queued commands drain): then reset
    sim.wait_sim(0.5)
    res = sim.g.call(sim.reset_client, ResetSim.Request(clear_objects=True))
    assert res.success
    sim.wait_sim(0.3)
    np.testing.assert_allclose(sim.q(), CONFIG.robot["home"], atol=1e-3)
    assert list(sim.info().placed) == ["", ""]


def lockstep_run(ros_graph, name: str, n: int = 25) -> np.ndarray:
    """Drive a lockstep sim with a fixed command sequence; returns every state it published."""
    ros_graph.start(name, "haptic_sim", "sim_node", parameters={"lockstep": True})
    node = ros_graph.node
    states: dict[float, np.ndarray] = {}

    def on_state(m: JointState) -> None:
        states[to_seconds(m.header.stamp)] = np.r_[m.position, m.velocity, m.effort]

    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)
    sub = node.create_subscription(JointState, "joint_states", on_state, qos)
    pub = node.create_publisher(JointImpedanceCommand, "joint_impedance_command", 50)
    ros_graph.spin_until(lambda: 0.0 in states and pub.get_subscription_count(), 20, "lockstep sim")
    home = np.array(CONFIG.robot["home"])
    for k in range(n):
        q = home + 0.02 * math.sin(0.3 * k) * np.ones(7)
        pub.publish(JointImpedanceCommand(position=q.tolist()))
        t = round((k + 1) * STATE_PERIOD, 6)
        ros_graph.spin_until(lambda t=t: any(abs(s - t) < 1e-9 for s in states), 20, f"t={t}")
    ros_graph.stop(name)
    node.destroy_subscription(sub)
    node.destroy_publisher(pub)
    return np.array([states[s] for s in sorted(states)])


def test_lockstep_is_reproducible_and_advances_one_period_per_command(ros_graph):
    a = lockstep_run(ros_graph, "haptic_sim")
    b = lockstep_run(ros_graph, "haptic_sim")
    assert a.shape == (26, 21)  # the initial state + one per command, nothing skipped
    assert np.abs(a[-1, :7] - a[0, :7]).max() > 1e-3  # the arm really moved
    np.testing.assert_array_equal(a, b)


def stamped_lockstep(ros_graph, lag: int):
    """A lockstep sim with `lockstep_lag`; returns (publish(q, stamp), stamps seen so far)."""
    ros_graph.start("haptic_sim", "haptic_sim", "sim_node",
                    parameters={"lockstep": True, "lockstep_lag": lag})
    node, seen = ros_graph.node, set()
    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)
    node.create_subscription(JointState, "joint_states",
                             lambda m: seen.add(round(to_seconds(m.header.stamp), 6)), qos)
    pub = node.create_publisher(JointImpedanceCommand, "joint_impedance_command", 50)
    ros_graph.spin_until(lambda: 0.0 in seen and pub.get_subscription_count(), 20, "sim")
    home = np.array(CONFIG.robot["home"])

    def publish(stamp: float) -> None:
        cmd = JointImpedanceCommand(position=home.tolist())
        cmd.header.stamp.sec = int(stamp)
        cmd.header.stamp.nanosec = round((stamp - int(stamp)) * 1e9)
        pub.publish(cmd)

    return publish, seen


def test_lockstep_answers_each_state_once(ros_graph):
    """A command stamped like one that already made a step (the controller's immediate command
    on a new target) updates the command but does not step: one circulating command."""
    publish, seen = stamped_lockstep(ros_graph, lag=0)
    t = [round(k * STATE_PERIOD, 6) for k in range(4)]
    publish(0.0)  # unstamped: steps
    ros_graph.spin_until(lambda: t[1] in seen, 20, "t1")
    publish(t[1])
    ros_graph.spin_until(lambda: t[2] in seen, 20, "t2")
    publish(t[1])  # answers t1 again: no step (the held t2 is re-published meanwhile)
    end = time.monotonic() + 0.6
    ros_graph.spin_until(lambda: time.monotonic() > end, 5, "0.6 s")
    assert t[3] not in seen and max(seen) == t[2]
    publish(t[2])
    ros_graph.spin_until(lambda: t[3] in seen, 20, "t3")


def test_lockstep_lag_one_runs_one_state_ahead(ros_graph):
    """lockstep_lag 1: the first command moves two periods; from then on the command answering
    state k moves the sim from k+1 to k+2."""
    publish, seen = stamped_lockstep(ros_graph, lag=1)
    t = [round(k * STATE_PERIOD, 6) for k in range(5)]
    publish(0.0)
    ros_graph.spin_until(lambda: t[2] in seen, 20, "t2 after one command")
    end = time.monotonic() + 0.4
    ros_graph.spin_until(lambda: time.monotonic() > end, 5, "0.4 s")
    assert t[3] not in seen  # and no further without a command
    publish(t[1])
    ros_graph.spin_until(lambda: t[3] in seen, 20, "t3")
    publish(t[2])
    ros_graph.spin_until(lambda: t[4] in seen, 20, "t4")


def test_real_time_factor_paces_the_simulation(ros_graph):
    sim = SimPeer(ros_graph, real_time_factor=0.5)
    t0_sim, t0 = sim.now(), time.monotonic()
    ros_graph.spin_until(lambda: time.monotonic() - t0 > 2.0, 10, "2 s wall")
    advanced = sim.now() - t0_sim
    # an upper bound only (a slow machine may fall behind, it can never run ahead)
    assert 0.2 < advanced < 1.0 + 0.15
