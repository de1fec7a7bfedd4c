"""Fuzzing every service, action goal and command topic of every node, through
the real running nodes (hypothesis, seeded with `derandomize`, so every run sends the same
requests).

Two graphs, each started once for its tests: the glance stack as the glance graph runs it (sim in
lockstep, Cartesian controller, glance controller) plus the HAM agent; and the mock driver with
the two adapters, tactile_viz and robot_state_publisher (their inputs remapped to private topics
so nothing else publishes there). Every request is one a node must refuse: NaN, inf, huge
values, wrong array sizes, unknown zones / objects / joints, empty and very long strings, wrong
frame_ids, zero and non-unit quaternions, negative limits, a command stamped for a state not
published yet. For each one the node answers with an explicit error in its interface's
convention (a service: success false and a message; an action: aborted with an error outcome
and message; a driver command: `rejected_commands` grows by one; a Cartesian target: the
controller logs "target rejected" and stays IDLE; a stream node: the message is dropped,
counted and logged, nothing is published for it), nothing moves (the joints stay within STILL
of where they were), no node dies, and good requests work afterwards (a glance and an
identification through the whole stack, a driver command, a placement).

Interfaces without request fields (`driver/info`, `sim/info`, `controller/stop`,
`ft_sensor/tare`, `operator/confirm`) and `sim/reset` (one bool, both values valid) have nothing
to refuse; they are not fuzzed.

`HAPTIC_FULL_RELIABILITY=1` multiplies the example counts by `HAPTIC_FUZZ_SCALE` (10); the
count of requests per interface is printed at the end of the module (the reliability report
quotes it).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import re
import time
from collections import Counter
from dataclasses import dataclass

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, WrenchStamped
from haptic_bringup.graph_harness import RosGraph
from haptic_bringup.graph_spec import share_dir
from haptic_common.zones import PHI_LIMIT
from haptic_msgs.action import ExecuteGlance, IdentifyObject, RefineHam, TrainHam
from haptic_msgs.msg import CartesianTarget, ControllerState, JointImpedanceCommand
from haptic_msgs.srv import GetDriverInfo, GetSimInfo, PlaceObject
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image, JointState
from tf2_msgs.msg import TFMessage

FULL = os.environ.get("HAPTIC_FULL_RELIABILITY") == "1"
SCALE = int(os.environ.get("HAPTIC_FUZZ_SCALE", "10")) if FULL else 1
COUNTS: Counter[str] = Counter()  # interface -> requests fuzzed
KINDS: dict[str, set[str]] = {}  # interface -> the kinds of bad request sent to it


def sent(interface: str, kind: str) -> None:
    COUNTS[interface] += 1
    KINDS.setdefault(interface, set()).add(kind)


def assert_every_kind_sent(interface: str, kinds) -> None:
    """The seeded examples reached every kind of bad request (a new kind, or fewer examples,
    must not silently drop one)."""
    missing = set(kinds) - KINDS.get(interface, set())
    assert not missing, f"{interface}: no example of {sorted(missing)}"
R = ExecuteGlance.Result
ZONES = ("zone_1", "zone_2")
OBJECTS = ("cuboid", "prism", "half_cylinder", "house")
NONFINITE = (math.nan, math.inf, -math.inf)
F32_MAX = float(np.finfo(np.float32).max)
STILL = 1e-4  # rad: a joint that moved less than this did not move (held, gravity-compensated)


def fuzz(examples: int):
    """hypothesis settings: `examples` (x SCALE), reproducible, no shrinking (a failing example
    is reported as sent: shrinking would replay many requests against the live graph)."""
    return settings(max_examples=examples * SCALE, deadline=None, derandomize=True,
                    database=None, phases=(Phase.explicit, Phase.generate),
                    suppress_health_check=list(HealthCheck))


@pytest.fixture(scope="module", autouse=True)
def _report(request):
    yield
    lines = [f"  {name}: {n}" for name, n in sorted(COUNTS.items())]
    text = "\nfuzzed requests per interface:\n" + "\n".join(lines) + \
        f"\n  total: {sum(COUNTS.values())}"
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    with capture.global_and_fixture_disabled() if capture else contextlib.nullcontext():
        if reporter is not None:
            reporter.write_line(text)
        else:
            print(text)


# ------------------------------------------------------------------------------- strategies
# Strings a node must not take for a name: empty, odd unicode, very long (never NUL, which the
# client library cannot send inside a string, and never a surrogate, which is no UTF-8).
CHARS = st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00")
LONG = st.builds(lambda c, n: c * n, CHARS, st.integers(1_000, 100_000))
TEXT = st.one_of(st.just(""), st.text(CHARS, max_size=40), LONG,
                 st.sampled_from(["zone_3", "Zone_1", "zone_1 ", " zone_1", "zone/1", "*", "..",
                                  "lwr_joint_8", "LWR_JOINT_1", "cube", "world", "lwr_base"]))
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)
HUGE = st.floats(min_value=1e3, max_value=1e308).flatmap(lambda v: st.sampled_from([v, -v]))
BAD_FLOAT = st.one_of(st.sampled_from(NONFINITE), HUGE)
NEGATIVE = st.one_of(st.floats(max_value=-1e-300, allow_infinity=True),
                     st.sampled_from(NONFINITE))


def unknown(known) -> st.SearchStrategy[str]:
    return TEXT.filter(lambda s: s not in known)


@dataclass(frozen=True)
class Limits:
    """What a driver's `driver/info` says it accepts, and where the arm is."""

    joints: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    max_stiffness: np.ndarray
    max_damping: np.ndarray
    max_step: float
    q: np.ndarray  # measured now
    stamp: Time  # of the measured state

    @classmethod
    def of(cls, info: GetDriverInfo.Response, state: JointState) -> Limits:
        return cls(tuple(info.joint_names), np.array(info.joint_lower),
                   np.array(info.joint_upper), np.array(info.max_stiffness),
                   np.array(info.max_damping), float(info.max_command_step),
                   np.array(state.position), state.header.stamp)


COMMAND_KINDS = ("unknown name", "duplicate name", "missing name", "extra name",
                 "non-finite position", "position length", "outside range", "jump",
                 "bad stiffness", "bad damping", "torque", "future stamp")


def _bad_gain(draw, vmax: np.ndarray) -> list[float]:
    n = len(vmax)
    how = draw(st.sampled_from(["length", "non-finite", "negative", "above max"]))
    if how == "length":
        size = draw(st.integers(1, 40).filter(lambda k: k != n))
        return draw(st.lists(st.floats(0.0, 10.0), min_size=size, max_size=size))
    gains = (vmax * draw(st.floats(0.0, 1.0))).tolist()
    j = draw(st.integers(0, n - 1))
    gains[j] = {"non-finite": draw(st.sampled_from(NONFINITE)),
                "negative": draw(st.floats(max_value=-1e-9, allow_infinity=True)),
                "above max": float(vmax[j]) + draw(st.floats(1e-6, 1e300))}[how]
    return gains


@st.composite
def bad_commands(draw, lim: Limits, kind: str) -> tuple[str, JointImpedanceCommand]:
    """A JointImpedanceCommand of `kind` that the driver contract (C4, C6) makes every driver
    refuse."""
    n = len(lim.joints)
    q = lim.q.copy()
    order = draw(st.permutations(range(n)))
    names = [lim.joints[i] for i in order] if draw(st.booleans()) else []
    stiff = (lim.max_stiffness * 0.5).tolist() if draw(st.booleans()) else []
    damp = (lim.max_damping * 0.5).tolist() if draw(st.booleans()) else []
    torque: list[float] = [0.0] * n if draw(st.booleans()) else []
    if kind in ("unknown name", "duplicate name", "missing name", "extra name"):
        names = [lim.joints[i] for i in order]
        if kind == "unknown name":
            names[draw(st.integers(0, n - 1))] = draw(unknown(lim.joints))
        elif kind == "duplicate name":
            i, k = draw(st.lists(st.integers(0, n - 1), min_size=2, max_size=2, unique=True))
            names[i] = names[k]
        elif kind == "missing name":
            drop = draw(st.integers(0, n - 1))
            names.pop(drop)
            order = [o for i, o in enumerate(order) if i != drop]
        else:
            names.append(draw(st.one_of(unknown(lim.joints), st.sampled_from(lim.joints))))
            order = [*order, 0]
    positions = [float(q[o]) for o in order] if names else q.tolist()
    if kind == "non-finite position":
        positions[draw(st.integers(0, len(positions) - 1))] = draw(st.sampled_from(NONFINITE))
    elif kind == "position length":
        names = []
        size = draw(st.integers(0, 40).filter(lambda k: k != n))
        positions = draw(st.lists(st.floats(-1.0, 1.0), min_size=size, max_size=size))
    elif kind in ("outside range", "jump"):
        j = draw(st.integers(0, n - 1))
        if kind == "outside range":
            over = draw(st.floats(1e-6, 1e300))
            v = lim.upper[j] + over if draw(st.booleans()) else lim.lower[j] - over
        else:  # inside the range, more than max_step from the measured position
            room_up, room_down = lim.upper[j] - q[j], q[j] - lim.lower[j]
            up = room_up > room_down
            room = max(room_up, room_down)
            step = draw(st.floats(lim.max_step + 1e-3, max(room, lim.max_step + 2e-3)))
            v = min(q[j] + step, lim.upper[j]) if up else max(q[j] - step, lim.lower[j])
        k = names.index(lim.joints[j]) if names else j
        positions[k] = float(v)
    elif kind == "bad stiffness":
        stiff = _bad_gain(draw, lim.max_stiffness)
    elif kind == "bad damping":
        damp = _bad_gain(draw, lim.max_damping)
    elif kind == "torque":
        size = draw(st.integers(1, 40))
        torque = draw(st.lists(st.floats(-1e3, 1e3), min_size=size, max_size=size))
        torque[draw(st.integers(0, size - 1))] = draw(st.one_of(
            st.floats(1e-300, 1e300), st.floats(-1e300, -1e-300), st.sampled_from(NONFINITE)))
    msg = JointImpedanceCommand(name=names, position=positions, stiffness=stiff, damping=damp,
                                torque=torque)
    msg.header.frame_id = draw(TEXT)
    # unstamped, answering the current state (as the controller's commands do) or an older one
    msg.header.stamp = draw(st.sampled_from([Time(), lim.stamp, Time(nanosec=1)]))
    if kind == "future stamp":  # a good command answering a state not published yet (C4):
        # 1 s on at least (the driver may be a state or two past the one seen here)
        now = lim.stamp.sec * 10**9 + lim.stamp.nanosec
        t = now + draw(st.integers(10**9, 2**30 * 10**9))
        msg.header.stamp = Time(sec=t // 10**9, nanosec=t % 10**9)
    return kind, msg


# ------------------------------------------------------------------------------- drivers
class Driver:
    """The test's view of a driver: its limits, its last joint state, its rejected count."""

    def __init__(self, g: RosGraph) -> None:
        self.g = g
        self.last: JointState | None = None
        g.node.create_subscription(JointState, "joint_states", self._on_joints,
                                   qos_profile_sensor_data)
        self.info_client = g.client(GetDriverInfo, "driver/info", timeout=90)
        self.pub = g.node.create_publisher(JointImpedanceCommand, "joint_impedance_command", 10)
        g.spin_until(lambda: self.last is not None and self.pub.get_subscription_count() > 0,
                     60, "the driver's joint state and its command subscription")
        self.limits = Limits.of(self.info(), self.last)

    def _on_joints(self, msg: JointState) -> None:
        self.last = msg

    def sim_clients(self):
        """(sim/place_object, sim/info) clients, made once."""
        if not hasattr(self, "_sim_clients"):
            self._sim_clients = (self.g.client(PlaceObject, "sim/place_object"),
                                 self.g.client(GetSimInfo, "sim/info"))
        return self._sim_clients

    def info(self) -> GetDriverInfo.Response:
        return self.g.call(self.info_client, GetDriverInfo.Request())

    def limits_now(self) -> Limits:
        """The limits with the measured state of now."""
        self.g.executor.spin_once(timeout_sec=0.02)
        return dataclasses.replace(self.limits, q=np.array(self.last.position),
                                   stamp=self.last.header.stamp)

    def assert_still(self, before: np.ndarray, what: str) -> None:
        """The arm did not move since `before` (a refused command holds the last one)."""
        t = time.monotonic() + 0.15  # a republish period (0.1 s) and then some
        self.g.spin_until(lambda: time.monotonic() > t, 5, "a moment")
        np.testing.assert_allclose(self.position(), before, atol=STILL, err_msg=what)

    def position(self) -> np.ndarray:
        self.g.executor.spin_once(timeout_sec=0.02)
        return np.array(self.last.position)

    def fuzz_commands(self, data, interface: str) -> list[tuple[str, int, int, float]]:
        """One bad command of every kind: (kind, refusals counted before, after, how far the
        arm moved [rad]) for each."""
        out = []
        for kind in COMMAND_KINDS:
            rejected = self.info().rejected_commands
            _, msg = data.draw(bad_commands(self.limits_now(), kind), label=kind)
            self.pub.publish(msg)
            sent(interface, kind)
            got: list[int] = []

            def counted(want=rejected + 1, got=got) -> bool:
                got.append(self.info().rejected_commands)
                return got[-1] >= want

            self.g.spin_until(counted, 10, f"{interface} to reject a '{kind}' command")
            moved = float(np.abs(self.position() - self.limits.q).max())
            out.append((kind, rejected, got[-1], moved))
        return out

    def moved_since(self, before: np.ndarray) -> float:
        """How far the arm moved since `before` [rad], a republish period (0.1 s) later."""
        t = time.monotonic() + 0.15
        self.g.spin_until(lambda: time.monotonic() > t, 5, "a moment")
        return float(np.abs(self.position() - before).max())

    def good_command(self) -> None:
        """A command at the measured position is accepted (the state steps, nothing is
        rejected)."""
        rejected = self.info().rejected_commands
        stamp = self.last.header.stamp
        self.pub.publish(JointImpedanceCommand(name=list(self.limits.joints),
                                               position=self.position().tolist()))
        self.g.spin_until(lambda: self.last.header.stamp != stamp, 10,
                          "a step on a good command")
        assert self.info().rejected_commands == rejected


PLACE_KINDS = ("zone", "object", "offset")


@st.composite
def bad_placements(draw, zones, objects, half_width: float, mock: bool, kind: str):
    """A PlaceObject request of `kind` the driver must refuse (the mock: also any offset, any
    zone but the recorded one)."""
    zone = draw(st.sampled_from(zones))
    obj = draw(st.sampled_from([*objects, ""]))
    off = [0.0, 0.0, 0.0] if mock else [draw(st.floats(-half_width, half_width)),
                                        draw(st.floats(-half_width, half_width)),
                                        draw(st.floats(-math.pi, math.pi))]
    if kind == "zone":
        zone = draw(unknown(zones))
    elif kind == "object":
        obj = draw(unknown((*objects, "")))
    else:
        i = draw(st.integers(0, 2))
        if mock:
            off[i] = draw(ANY_FLOAT.filter(lambda v: v != 0.0))
        else:
            limit = math.pi if i == 2 else half_width
            off[i] = draw(st.one_of(st.sampled_from(NONFINITE),
                                    st.floats(limit * (1 + 1e-6), 1e308),
                                    st.floats(-1e308, -limit * (1 + 1e-6))))
    return kind, PlaceObject.Request(object=obj, zone=zone, dx=off[0], dy=off[1], dyaw=off[2])


def fuzz_placements(g: RosGraph, drv: Driver, data, interface: str, mock: bool):
    """Six bad placements: their answers (kind, request, response), the placed objects
    before and after, and how far the arm moved [rad]."""
    place, info = drv.sim_clients()
    sim = g.call(info, GetSimInfo.Request())
    before = drv.position()
    answers = []
    for kind in PLACE_KINDS * 2:  # six requests per example: the service answers in ~ms
        _, req = data.draw(bad_placements(tuple(sim.zones), tuple(sim.objects),
                                          min(sim.zone_half_widths), mock, kind), label=kind)
        answers.append((kind, req, g.call(place, req)))
        sent(interface, kind)
    after = list(g.call(info, GetSimInfo.Request()).placed)
    return answers, list(sim.placed), after, drv.moved_since(before)


# ------------------------------------------------------------------------------- the glance stack
class GlanceStack:
    """sim (lockstep, the glance graph's parameters) + controllers + glance controller + agent."""

    @staticmethod
    def start(g: RosGraph) -> None:
        g.start_glance_stack()
        g.start("ham_agent", "ham_agent", "ham_agent_node",
                params=[share_dir("ham_agent") / "config/ham_agent.yaml"])

    def __init__(self, g: RosGraph) -> None:
        """The test's side, once the processes `start` started are up."""
        self.g = g
        self.ctrl: ControllerState | None = None
        g.node.create_subscription(ControllerState, "controller/state", self._on_ctrl, 10)
        self.driver = Driver(g)
        self.glance = g.action_client(ExecuteGlance, "execute_glance", timeout=90)
        self.identify = g.action_client(IdentifyObject, "identify_object", timeout=90)
        self.train = g.action_client(TrainHam, "train_ham", timeout=90)
        self.refine = g.action_client(RefineHam, "refine_ham", timeout=90)
        self.target = g.node.create_publisher(CartesianTarget, "target", 10)
        self.target_pose = g.node.create_publisher(PoseStamped, "target_pose", 10)
        g.spin_until(lambda: self.ctrl is not None and self.target.get_subscription_count() > 0
                     and self.target_pose.get_subscription_count() > 0, 60,
                     "the controller's state and target subscriptions")

    def _on_ctrl(self, msg: ControllerState) -> None:
        self.ctrl = msg

    def rejections(self) -> int:
        return self.g.log("cartesian_impedance_controller").count("target rejected")

    def alive(self) -> None:
        for name, proc in self.g.procs.items():
            assert proc.poll() is None, f"{name} died ({proc.returncode}):\n{self.g.log(name)}"


@pytest.fixture(scope="module")
def graphs(tmp_path_factory):
    """Both graphs' processes, started together (their start-up overlaps), each in its own
    leased domain; every process is stopped at the end of the module."""
    made = []
    try:
        for name, cls in (("glance_stack", GlanceStack), ("views", DriverAndViews)):
            g = RosGraph(tmp_path_factory.mktemp(f"fuzz_{name}") / "logs")
            made.append(g)
            cls.start(g)
        yield dict(zip(("glance_stack", "views"), made, strict=True))
    finally:
        for g in made:
            g.close()


@pytest.fixture(scope="module")
def stack(graphs) -> GlanceStack:
    return GlanceStack(graphs["glance_stack"])


@fuzz(5)
@given(data=st.data())
def test_sim_refuses_bad_joint_commands_without_moving(stack, data) -> None:
    for kind, before, after, moved in stack.driver.fuzz_commands(
            data, "haptic_sim joint_impedance_command"):
        assert after == before + 1, f"{kind}: rejected_commands {before} -> {after}"
        assert moved < STILL, f"the arm moved {moved:.2e} rad on a rejected '{kind}' command"


@fuzz(8)
@given(data=st.data())
def test_sim_refuses_bad_placements(stack, data) -> None:
    answers, placed, after, moved = fuzz_placements(stack.g, stack.driver, data,
                                                    "haptic_sim sim/place_object", mock=False)
    for kind, req, res in answers:
        assert not res.success and res.message, f"{kind}: {req} -> {res}"
    assert after == placed and moved < STILL, (placed, after, moved)


TARGET_KINDS = ("position non-finite", "position unreachable", "quaternion zero",
                "quaternion non-unit", "quaternion non-finite", "frame", "limit",
                "stiffness", "damping", "deviation threshold", "contact force")
POSE_KINDS = TARGET_KINDS[:6]


@st.composite
def bad_targets(draw, base: ControllerState, lim: Limits, kind: str):
    """A CartesianTarget the controller must refuse: the current pose with one thing wrong."""
    t = CartesianTarget()
    t.pose.header.frame_id = draw(st.sampled_from(["", "world"]))
    a = base.actual_pose  # copied: the received message stays as it came
    p, o = t.pose.pose.position, t.pose.pose.orientation
    p.x, p.y, p.z = a.position.x, a.position.y, a.position.z
    o.w, o.x, o.y, o.z = a.orientation.w, a.orientation.x, a.orientation.y, a.orientation.z
    axis = draw(st.sampled_from("xyz"))
    if kind == "position non-finite":
        setattr(p, axis, draw(st.sampled_from(NONFINITE)))
    elif kind == "position unreachable":
        setattr(p, axis, draw(st.floats(5.0, 1e308)) * draw(st.sampled_from([1.0, -1.0])))
    elif kind.startswith("quaternion"):
        q = {"quaternion zero": (0.0, 0.0, 0.0, 0.0),
             "quaternion non-finite": (draw(st.sampled_from(NONFINITE)), o.x, o.y, o.z)}.get(kind)
        if q is None:  # a unit quaternion scaled off the unit sphere
            s = draw(st.one_of(st.floats(0.0, 0.99), st.floats(1.01, 1e150)))
            q = (o.w * s, o.x * s, o.y * s, o.z * s)
        o.w, o.x, o.y, o.z = q
    elif kind == "frame":
        t.pose.header.frame_id = draw(unknown(("", "world", "lwr_base")))
    elif kind == "limit":
        field = draw(st.sampled_from(["max_linear_velocity", "max_linear_acceleration",
                                      "max_angular_velocity", "max_angular_acceleration"]))
        setattr(t, field, draw(NEGATIVE))
    elif kind in ("stiffness", "damping"):
        gains = _bad_gain(draw, lim.max_stiffness if kind == "stiffness" else lim.max_damping)
        setattr(t, f"joint_{kind}", gains)
    elif kind == "deviation threshold":
        t.deviation_threshold = draw(NEGATIVE)
    else:
        t.max_contact_force = draw(NEGATIVE)
    return kind, t


def _send_targets(stack: GlanceStack, data, kinds, pose_only: bool) -> None:
    before = stack.driver.position()
    for kind in kinds:
        _, t = data.draw(bad_targets(stack.ctrl, stack.driver.limits, kind), label=kind)
        n = stack.rejections()
        if pose_only:
            stack.target_pose.publish(t.pose)
            sent("cartesian_impedance_controller target_pose", kind)
        else:
            stack.target.publish(t)
            sent("cartesian_impedance_controller target", kind)
        stack.g.spin_until(lambda n=n: stack.rejections() > n, 10,
                           f"the controller to reject a '{kind}' target")
        assert stack.ctrl.state == ControllerState.IDLE, stack.ctrl.message
    stack.driver.assert_still(before, "bad targets")


@fuzz(6)
@given(data=st.data())
def test_controller_refuses_bad_targets_without_moving(stack, data) -> None:
    _send_targets(stack, data, TARGET_KINDS, pose_only=False)


@fuzz(6)
@given(data=st.data())
def test_controller_refuses_bad_target_poses_without_moving(stack, data) -> None:
    _send_targets(stack, data, POSE_KINDS, pose_only=True)


GLANCE_KINDS = ("zone", "x", "phi")


@st.composite
def bad_glances(draw, kind: str):
    zone, x, phi = draw(st.sampled_from(ZONES)), draw(st.floats(-1, 1)), \
        draw(st.floats(-PHI_LIMIT, PHI_LIMIT))
    if kind == "zone":
        zone, x, phi = draw(unknown(ZONES)), draw(ANY_FLOAT), draw(ANY_FLOAT)
    elif kind == "x":
        x = draw(st.one_of(st.sampled_from(NONFINITE), st.floats(1.0, 1e308, exclude_min=True),
                           st.floats(-1e308, -1.0, exclude_max=True)))
    else:
        phi = draw(st.one_of(st.sampled_from(NONFINITE), st.floats(PHI_LIMIT + 1e-6, 1e308),
                             st.floats(-1e308, -PHI_LIMIT - 1e-6)))
    return kind, ExecuteGlance.Goal(zone=zone, x=x, phi=phi)


@fuzz(15)
@given(data=st.data())
def test_glance_controller_refuses_bad_goals_without_moving(stack, data) -> None:
    before = stack.driver.position()
    for kind in GLANCE_KINDS:
        _, goal = data.draw(bad_glances(kind), label=kind)
        res, status = stack.g.run_action(stack.glance, goal)
        sent("glance_controller execute_glance", kind)
        assert status == GoalStatus.STATUS_ABORTED, (kind, goal, res)
        assert res.outcome == R.INVALID and res.message, (kind, goal, res)
    stack.driver.assert_still(before, "bad glance goals")


@st.composite
def bad_identifications(draw, kind: str):
    if kind == "zone":  # an unknown zone, any model
        return kind, IdentifyObject.Goal(zone=draw(unknown(ZONES)),
                                         num_glances=draw(st.integers(0, 10)))
    if kind == "confidence":  # a stop-when-sure threshold that is no probability
        return kind, IdentifyObject.Goal(zone=draw(st.sampled_from(ZONES)),
                                         num_glances=draw(st.integers(1, 10)),
                                         confidence=draw(st.one_of(
                                             st.floats(min_value=1.01, max_value=1e30),
                                             st.floats(min_value=-1e30, max_value=-1e-3),
                                             st.sampled_from(NONFINITE))))
    return kind, IdentifyObject.Goal(zone=draw(st.sampled_from(ZONES)),
                                     num_glances=draw(st.integers(11, 2**32 - 1)))


IDENTIFY_KINDS = ("zone", "glances", "confidence")
IDENTIFY_WHY = {"zone": "zone", "glances": "checkpoint", "confidence": "confidence"}


@fuzz(6)
@given(data=st.data())
def test_agent_refuses_bad_goals_without_moving(stack, data) -> None:
    before = stack.driver.position()
    for kind in IDENTIFY_KINDS:
        _, goal = data.draw(bad_identifications(kind), label=kind)
        res, status = stack.g.run_action(stack.identify, goal, timeout=60)
        sent("ham_agent identify_object", kind)
        assert status == GoalStatus.STATUS_ABORTED and not res.success, (kind, goal, res)
        assert res.message and IDENTIFY_WHY[kind] in res.message, (kind, goal, res.message)
    stack.driver.assert_still(before, "bad identify goals")


@st.composite
def bad_trainings(draw, kind: str):
    """train_ham goals that must be refused before any training starts: a glance count out of
    range, or a dataset / config path that names no file (never empty: that is the shipped one)."""
    missing = st.builds(lambda t: "/nonexistent/" + t, st.text(CHARS, min_size=1, max_size=40))
    if kind == "glances":
        return kind, TrainHam.Goal(glances=draw(st.sampled_from([0, 11, 2**32 - 1])),
                                   dataset=draw(missing))
    if kind == "dataset":
        return kind, TrainHam.Goal(glances=draw(st.integers(1, 10)), dataset=draw(missing),
                                   steps=draw(st.integers(0, 2**32 - 1)))
    return kind, TrainHam.Goal(glances=draw(st.integers(1, 10)), dataset=draw(missing),
                               config=draw(missing))


TRAIN_KINDS = ("glances", "dataset", "config")


@st.composite
def bad_refinements(draw, kind: str):
    """refine_ham goals refused before any glance: glance count, budget, jitter, eval or
    validation placements, zone."""
    n = draw(st.integers(1, 10))
    if kind == "glances":
        return kind, RefineHam.Goal(zone="zone_1", glances=draw(st.sampled_from([0, 11])),
                                    budget=draw(st.integers(0, 100)))
    if kind == "budget":
        return kind, RefineHam.Goal(zone="zone_1", glances=n, budget=draw(st.integers(0, n - 1)))
    if kind == "jitter":
        bad = st.one_of(st.floats(min_value=0.051, max_value=1e300), NEGATIVE)
        if draw(st.booleans()):
            return kind, RefineHam.Goal(zone="zone_1", glances=n, budget=n, jitter_xy=draw(bad))
        return kind, RefineHam.Goal(zone="zone_1", glances=n, budget=n,
                                    jitter_yaw=draw(st.one_of(st.floats(min_value=3.15,
                                                                        max_value=1e300),
                                                              NEGATIVE)))
    if kind == "presentations":
        field = draw(st.sampled_from(["eval_presentations", "validation_presentations"]))
        return kind, RefineHam.Goal(zone="zone_1", glances=n, budget=n,
                                    **{field: draw(st.integers(101, 2**32 - 1))})
    return kind, RefineHam.Goal(zone=draw(unknown(ZONES)), glances=n, budget=n)


REFINE_KINDS = ("glances", "budget", "jitter", "presentations", "zone")
REFINE_WHY = {"glances": "glances", "budget": "budget", "jitter": "jitter",
              "presentations": "_presentations must be <=", "zone": "placing"}


@fuzz(4)
@given(data=st.data())
def test_agent_refuses_bad_refinements_without_moving(stack, data) -> None:
    before = stack.driver.position()
    for kind in REFINE_KINDS:
        _, goal = data.draw(bad_refinements(kind), label=kind)
        res, status = stack.g.run_action(stack.refine, goal, timeout=60)
        sent("ham_agent refine_ham", kind)
        assert status == GoalStatus.STATUS_ABORTED and not res.success, (kind, goal, res)
        assert REFINE_WHY[kind] in res.message and res.glances_used == 0, (kind, res.message)
    stack.driver.assert_still(before, "bad refine goals")


@fuzz(4)
@given(data=st.data())
def test_agent_refuses_bad_trainings(stack, data) -> None:
    for kind in TRAIN_KINDS:
        _, goal = data.draw(bad_trainings(kind), label=kind)
        res, status = stack.g.run_action(stack.train, goal, timeout=60)
        sent("ham_agent train_ham", kind)
        assert status == GoalStatus.STATUS_ABORTED and not res.success and res.message, \
            (kind, goal, res)
        assert not res.checkpoint, (kind, goal, res)


def test_the_glance_stack_still_works_after_the_fuzzing(stack) -> None:
    """No node died, and good requests run: a placement, a glance, an identification."""
    for interface, kinds in (("haptic_sim joint_impedance_command", COMMAND_KINDS),
                             ("haptic_sim sim/place_object", PLACE_KINDS),
                             ("cartesian_impedance_controller target", TARGET_KINDS),
                             ("cartesian_impedance_controller target_pose", POSE_KINDS),
                             ("glance_controller execute_glance", GLANCE_KINDS),
                             ("ham_agent identify_object", IDENTIFY_KINDS),
                             ("ham_agent train_ham", TRAIN_KINDS),
                             ("ham_agent refine_ham", REFINE_KINDS)):
        assert_every_kind_sent(interface, kinds)
    stack.alive()
    g = stack.g
    place = g.client(PlaceObject, "sim/place_object")
    assert g.call(place, PlaceObject.Request(object="cuboid", zone="zone_1")).success
    res, status = g.run_action(stack.glance, ExecuteGlance.Goal(zone="zone_1", x=0.0, phi=0.0),
                               timeout=90)
    assert res.outcome == R.SUCCESS and status == GoalStatus.STATUS_SUCCEEDED, res.message
    res, status = g.run_action(stack.identify, IdentifyObject.Goal(zone="zone_1", num_glances=1),
                               timeout=90)
    assert res.success and status == GoalStatus.STATUS_SUCCEEDED, res.message
    stack.alive()


# ------------------------------------------------------------------------------- driver + views
class DriverAndViews:
    """The mock driver, the Myrmex and F/T adapters, tactile_viz and robot_state_publisher, each
    view's input on a topic of its own (`fuzz/...`), each adapter's output too."""

    @staticmethod
    def start(g: RosGraph) -> None:
        g.start("mock_driver", "haptic_drivers", "mock_driver",
                params=[share_dir("haptic_drivers") / "config/mock_driver.yaml"])
        adapters = share_dir("haptic_drivers") / "config/adapters.yaml"
        g.start("myrmex_adapter", "haptic_drivers", "myrmex_adapter", params=[adapters],
                remappings={"myrmex/raw": "fuzz/myrmex_raw", "tactile/image": "fuzz/myrmex_out"})
        g.start("ft_adapter", "haptic_drivers", "ft_adapter", params=[adapters],
                remappings={"ft_sensor/raw": "fuzz/ft_raw", "ft_sensor/wrench": "fuzz/ft_out"})
        g.start("tactile_viz", "haptic_viz", "tactile_viz",
                params=[share_dir("haptic_viz") / "config/tactile_viz.yaml"],
                parameters={"max_rate": 0.0}, remappings={"tactile/image": "fuzz/tactile"})
        g.start("robot_state_publisher", "haptic_viz", "robot_state_publisher",
                params=[share_dir("haptic_viz") / "config/robot_state_publisher.yaml"],
                remappings={"joint_states": "fuzz/joint_states"})

    def __init__(self, g: RosGraph) -> None:
        self.g = g
        self.driver = Driver(g)
        self.streams = {
            "myrmex_adapter": StreamNode(g, "myrmex_adapter", Image, "fuzz/myrmex_raw",
                                         Image, "fuzz/myrmex_out"),
            "ft_adapter": StreamNode(g, "ft_adapter", WrenchStamped, "fuzz/ft_raw",
                                     WrenchStamped, "fuzz/ft_out"),
            "tactile_viz": StreamNode(g, "tactile_viz", Image, "fuzz/tactile", Image,
                                      "tactile/image_mono8", qos=10),  # reliable depth 1 out
            "robot_state_publisher": StreamNode(g, "robot_state_publisher", JointState,
                                                "fuzz/joint_states", TFMessage, "/tf", qos=100),
        }
        for s in self.streams.values():
            s.wait_matched()


NATIVE_INPUT = {"myrmex_adapter": "myrmex/raw", "ft_adapter": "ft_sensor/raw",
                "tactile_viz": "tactile/image", "robot_state_publisher": "joint_states"}


class StreamNode:
    """A node that turns each input message into an output with the input's stamp, and drops
    (counts, logs) a bad one: send bad, then good, wait for the good one's output."""

    def __init__(self, g: RosGraph, name: str, in_type, in_topic: str, out_type,
                 out_topic: str, qos=qos_profile_sensor_data) -> None:
        self.g, self.name, self.in_topic = g, name, in_topic
        self.interface = f"{name} {NATIVE_INPUT[name]}"
        self.pub = g.node.create_publisher(in_type, in_topic, qos_profile_sensor_data)
        self.out_stamps: list[int] = []
        g.node.create_subscription(out_type, out_topic, self._on_out, qos)
        self.next_sec = 1000
        self.sent_bad = 0

    def _on_out(self, msg) -> None:
        header = msg.transforms[0].header if isinstance(msg, TFMessage) else msg.header
        self.out_stamps.append(header.stamp.sec)

    def wait_matched(self) -> None:
        self.g.spin_until(lambda: self.pub.get_subscription_count() > 0, 60,
                          f"{self.name} to subscribe {self.in_topic}")

    def send(self, bad, good, kind: str = "") -> bool:
        """Send `bad`, then `good`; wait for `good`'s output. Whether `bad` gave one."""
        sec_bad, sec_good = self.next_sec, self.next_sec + 1
        self.next_sec += 2
        _set_sec(bad, sec_bad)
        _set_sec(good, sec_good)
        self.pub.publish(bad)
        self.pub.publish(good)
        self.sent_bad += 1
        sent(self.interface, kind)
        self.g.spin_until(lambda: sec_good in self.out_stamps, 10,
                          f"{self.name}'s output for a good message after a bad one")
        return sec_bad in self.out_stamps

    def dropped(self) -> int:
        """The node's own count of dropped messages (its last throttled log line)."""
        counts = re.findall(r"\((\d+) so far\)", self.g.log(self.name))
        return int(counts[-1]) if counts else 0


def _set_sec(msg, sec: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, 0


@pytest.fixture(scope="module")
def views(graphs) -> DriverAndViews:
    return DriverAndViews(graphs["views"])


@fuzz(5)
@given(data=st.data())
def test_mock_driver_refuses_bad_joint_commands_without_moving(views, data) -> None:
    for kind, before, after, moved in views.driver.fuzz_commands(
            data, "mock_driver joint_impedance_command"):
        assert after == before + 1, f"{kind}: rejected_commands {before} -> {after}"
        assert moved < STILL, f"the arm moved {moved:.2e} rad on a rejected '{kind}' command"


@fuzz(8)
@given(data=st.data())
def test_mock_driver_refuses_bad_placements(views, data) -> None:
    answers, placed, after, moved = fuzz_placements(views.g, views.driver, data,
                                                    "mock_driver sim/place_object", mock=True)
    for kind, req, res in answers:
        assert not res.success and res.message, f"{kind}: {req} -> {res}"
    assert after == placed and moved < STILL, (placed, after, moved)


def _image(encoding: str, height: int, width: int, step: int, data: bytes,
           bigendian: int = 0) -> Image:
    return Image(encoding=encoding, height=height, width=width, step=step, data=data,
                 is_bigendian=bigendian)


RAW_KINDS = ("encoding", "size", "step", "data length", "counts")
IMAGE_KINDS = ("encoding", "size", "step", "data length", "non-finite", "range")
JOINT_STATE_KINDS = ("unknown name", "length", "non-finite")
STREAM_KINDS = {"myrmex_adapter": RAW_KINDS, "tactile_viz": IMAGE_KINDS,
                "ft_adapter": ("force", "torque", "both"),
                "robot_state_publisher": JOINT_STATE_KINDS}


@st.composite
def bad_raw_frames(draw, kind: str):
    """A Myrmex raw frame the adapter must drop (16 x 16 mono16 counts in [0, 4095])."""
    h = w = 16
    enc, step, be = "mono16", 32, draw(st.integers(0, 1))
    counts = np.full(256, 4095, np.uint16)
    if kind == "encoding":
        enc = draw(unknown(("mono16",)).filter(lambda s: len(s) < 1000))
    elif kind == "size":
        h, w = draw(st.tuples(st.integers(0, 64), st.integers(0, 64)).filter(
            lambda s: s != (16, 16)))
        step, counts = 2 * w, np.full(h * w, 4095, np.uint16)
    elif kind == "step":
        step = draw(st.integers(0, 2**32 - 1).filter(lambda s: s != 32))
    elif kind == "counts":
        counts[draw(st.integers(0, 255))] = draw(st.integers(4096, 65535))
    data = counts.astype(">u2" if be else "<u2").tobytes()
    if kind == "data length":
        n = draw(st.integers(0, 4 * len(data)).filter(lambda k: k != len(data)))
        data = (data * 5)[:n]
    return kind, _image(enc, h, w, step, data, be)


@st.composite
def bad_tactile_images(draw, kind: str):
    """A tactile image tactile_viz must drop (the contract: 16 x 16 32FC1 in [0, 1])."""
    h = w = 16
    enc = "32FC1"
    img = np.zeros((16, 16), np.float32)
    if kind == "encoding":
        enc = draw(unknown(("32FC1",)).filter(lambda s: len(s) < 1000))
    elif kind == "size":
        h, w = draw(st.tuples(st.integers(0, 64), st.integers(0, 64)).filter(
            lambda s: s != (16, 16)))
        img = np.zeros((h, w), np.float32)
    elif kind in ("non-finite", "range"):
        # float32 values (the image's): above 1 or below 0 as float32, not only as float64
        big = float(np.nextafter(np.float32(1.0), np.float32(2.0)))
        small = float(np.nextafter(np.float32(0.0), np.float32(-1.0)))
        v = draw(st.sampled_from(NONFINITE)) if kind == "non-finite" else draw(st.one_of(
            st.floats(big, F32_MAX, width=32), st.floats(-F32_MAX, small, width=32)))
        img[draw(st.integers(0, 15)), draw(st.integers(0, 15))] = v
    step = w * 4 if kind != "step" else draw(st.integers(0, 2**32 - 1).filter(
        lambda s: s != 64))
    data = img.tobytes()
    if kind == "data length":
        data = (data * 3)[:draw(st.integers(0, 3 * len(data)).filter(lambda k: k != len(data)))]
    return kind, _image(enc, h, w, step, data)


@st.composite
def bad_wrenches(draw, kind: str):
    msg = WrenchStamped()
    values = [0.0, 0.0, 3.8, 0.0, 0.0, 0.0]
    which = {"force": range(3), "torque": range(3, 6), "both": range(6)}[kind]
    for i in draw(st.lists(st.sampled_from(list(which)), min_size=1, max_size=6, unique=True)):
        values[i] = draw(st.sampled_from(NONFINITE))
    f, tq = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, tq.x, tq.y, tq.z = values
    msg.header.frame_id = draw(TEXT)
    return kind, msg


@st.composite
def bad_joint_states(draw, joints, kind: str):
    names = list(draw(st.permutations(joints)))[:draw(st.integers(1, len(joints)))]
    pos = [0.1] * len(names)
    if kind == "unknown name":
        names[draw(st.integers(0, len(names) - 1))] = draw(unknown(joints))
    elif kind == "length":
        pos = [0.1] * draw(st.integers(0, 20).filter(lambda k: k != len(names)))
    else:
        pos[draw(st.integers(0, len(pos) - 1))] = draw(st.sampled_from(NONFINITE))
    return kind, JointState(name=names, position=pos)


def _good(name: str, joints):
    if name == "myrmex_adapter":
        return _image("mono16", 16, 16, 32, np.full(256, 4095, "<u2").tobytes())
    if name == "tactile_viz":
        return _image("32FC1", 16, 16, 64, np.zeros(256, np.float32).tobytes())
    if name == "ft_adapter":
        return WrenchStamped()
    return JointState(name=list(joints), position=[0.0] * len(joints))


@fuzz(8)
@given(data=st.data())
def test_adapters_and_views_drop_bad_messages(views, data) -> None:
    joints = views.driver.limits.joints
    strategies = {"myrmex_adapter": bad_raw_frames, "tactile_viz": bad_tactile_images,
                  "ft_adapter": bad_wrenches,
                  "robot_state_publisher": lambda k: bad_joint_states(joints, k)}
    for name, strategy in strategies.items():
        for kind in STREAM_KINDS[name]:
            _, bad = data.draw(strategy(kind), label=f"{name} {kind}")
            assert not views.streams[name].send(bad, _good(name, joints), kind), \
                f"{name} published for a bad message ({kind})"


def test_views_counted_every_drop_and_the_driver_still_works(views) -> None:
    """Every dropped message was counted by its node (a last bad one after the log's 1 s
    throttle brings the count up to date), the mock driver takes a good command and a good
    placement, and no node died."""
    for interface, kinds in (("mock_driver joint_impedance_command", COMMAND_KINDS),
                             ("mock_driver sim/place_object", PLACE_KINDS),
                             *((s.interface, STREAM_KINDS[n]) for n, s in views.streams.items())):
        assert_every_kind_sent(interface, kinds)
    time.sleep(1.1)
    joints = views.driver.limits.joints
    last = {"myrmex_adapter": _image("mono8", 16, 16, 16, bytes(256)),
            "tactile_viz": _image("32FC1", 16, 16, 64, np.full(256, 2.0, np.float32).tobytes()),
            "ft_adapter": _nan_wrench(),
            "robot_state_publisher": JointState(name=["no_such_joint"], position=[0.0])}
    for name, s in views.streams.items():
        assert not s.send(last[name], _good(name, joints), "last"), name
        views.g.spin_until(lambda s=s: s.dropped() == s.sent_bad, 5,
                           f"{name}'s log to count {s.sent_bad} drops")
    views.driver.good_command()
    g = views.g
    place, _ = views.driver.sim_clients()
    assert g.call(place, PlaceObject.Request(object="prism", zone="zone_1")).success
    for name, proc in g.procs.items():
        assert proc.poll() is None, f"{name} died ({proc.returncode}):\n{g.log(name)}"


def _nan_wrench() -> WrenchStamped:
    msg = WrenchStamped()
    msg.wrench.force.x = math.nan
    return msg
