"""Fault injection helpers for the real graph: the robot stack (sim in lockstep, Cartesian
controller, glance controller) and the HAM agent as processes, with SIGKILL / SIGSTOP / SIGCONT,
restarts, `sim/reset`, and recorders of what every node said and commanded (wall-clock stamped
on arrival), so a test can measure fault -> reported error and check that the arm held."""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass, field

import numpy as np
from haptic_bringup.graph_spec import load_graph, share_dir
from haptic_common.messages import to_seconds
from haptic_msgs.action import ExecuteGlance, IdentifyObject
from haptic_msgs.msg import CartesianTarget, ControllerState, GlanceState, JointImpedanceCommand
from haptic_msgs.srv import PlaceObject, ResetSim
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState

SIM, CTRL, GLANCE, AGENT = ("haptic_sim", "cartesian_impedance_controller", "glance_controller",
                            "ham_agent")
# What each node logs once it serves (its log file is fresh per start): a restarted node's DDS
# endpoints are announced before that, and a killed one's linger, so "server ready" alone can
# mean the dead one.
READY = {SIM: "lockstep", CTRL: "controlling", GLANCE: "execute_glance ready",
         AGENT: "identify_object ready"}


def _node_specs() -> dict[str, tuple[str, str, list[str], dict]]:
    """name -> (package, executable, params files, overrides): as the demo graph runs them."""
    ctrl = share_dir("haptic_glance_controller") / "config"
    sim = next(n for n in load_graph("glance").nodes if n.name == SIM)
    return {
        SIM: ("haptic_sim", "sim_node", [str(share_dir("haptic_sim") / "config/sim.yaml")],
              dict(sim.parameters)),
        CTRL: ("haptic_glance_controller", "cartesian_controller_node",
               [str(ctrl / "cartesian_impedance_controller.yaml")], {}),
        GLANCE: ("haptic_glance_controller", "glance_node",
                 [str(ctrl / "glance_controller.yaml")], {}),
        AGENT: ("ham_agent", "ham_agent_node",
                [str(share_dir("ham_agent") / "config/ham_agent.yaml")], {}),
    }


@dataclass
class Recorder:
    """Every message of a topic with its arrival (monotonic) time."""

    items: list[tuple[float, object]] = field(default_factory=list)

    def __call__(self, msg) -> None:
        self.items.append((time.monotonic(), msg))

    def after(self, t: float) -> list:
        return [m for w, m in self.items if w > t]

    def between(self, t0: float, t1: float) -> list:
        return [m for w, m in self.items if t0 < w <= t1]

    def first_after(self, t: float, pred=lambda _m: True) -> tuple[float, object] | None:
        return next(((w, m) for w, m in self.items if w > t and pred(m)), None)

    @property
    def last(self):
        return self.items[-1][1] if self.items else None


class FaultStack:
    """The whole graph on one RosGraph, and the faults to inject into it."""

    def __init__(self, g, agent: bool = True) -> None:
        self.g = g
        self.specs = _node_specs()
        self.starts: dict[str, int] = {}
        self.stopped: set[str] = set()
        for name in (SIM, CTRL, GLANCE) + ((AGENT,) if agent else ()):
            self.start(name, wait=0)
        node = g.node
        self.joints, self.commands, self.ctrl = Recorder(), Recorder(), Recorder()
        self.glance_states, self.targets = Recorder(), Recorder()
        node.create_subscription(JointState, "joint_states", self.joints,
                                 qos_profile_sensor_data)
        node.create_subscription(JointImpedanceCommand, "joint_impedance_command",
                                 self.commands, 10)
        node.create_subscription(ControllerState, "controller/state", self.ctrl, 10)
        node.create_subscription(GlanceState, "glance/state", self.glance_states, 10)
        node.create_subscription(CartesianTarget, "target", self.targets, 10)
        self.glance = g.action_client(ExecuteGlance, "execute_glance", timeout=60)
        self.identify = g.action_client(IdentifyObject, "identify_object", timeout=90) \
            if agent else None
        self.sim_clients()
        g.spin_until(lambda: self.joints.items and self.ctrl.items, 30,
                     "joint states and controller states")

    # -- processes ---------------------------------------------------------------------------
    def start(self, name: str, overrides: dict | None = None, wait: float = 60.0) -> None:
        """Start (or restart) a node (with parameter `overrides`) and wait until it logs that it
        serves; a restart keeps the previous run's log as NAME.N.log."""
        n = self.starts.get(name, 0)
        log = self.g.log_dir / f"{name}.log"
        if n and log.exists():
            log.rename(self.g.log_dir / f"{name}.{n}.log")
        self.starts[name] = n + 1
        pkg, exe, params, base = self.specs[name]
        overrides = {**base, **(overrides or {})}
        self.g.start(name, pkg, exe, params=params, parameters=overrides or None)
        if wait:
            self.g.spin_until(lambda: READY[name] in self.g.log(name), wait,
                              f"{name} to start")

    def kill(self, name: str) -> float:
        """SIGKILL a node; the monotonic time of the fault (just before the signal)."""
        t = time.monotonic()
        self.g.kill(name)
        return t

    def pause(self, name: str) -> float:
        """SIGSTOP a node's process group; the time of the fault."""
        t = time.monotonic()
        os.killpg(self.g.procs[name].pid, signal.SIGSTOP)
        self.stopped.add(name)
        return t

    def resume(self, name: str) -> None:
        os.killpg(self.g.procs[name].pid, signal.SIGCONT)
        self.stopped.discard(name)

    def resume_all(self) -> None:
        for name in list(self.stopped):
            self.resume(name)

    def restore(self) -> None:
        """After a case (passed or not): every node running again, with fresh clients where
        it was restarted, so one failed case does not fail the ones after it."""
        self.resume_all()
        for name in (SIM, CTRL, GLANCE, AGENT):
            proc = self.g.procs.get(name)
            if proc is not None and proc.poll() is None:
                continue
            if proc is not None:  # exited on its own: forget it (its log stays)
                self.g.procs.pop(name)
            since, stamp = time.monotonic(), to_seconds(self.joints.last.header.stamp)
            self.start(name)
            if name == SIM:
                self.wait_new_driver(stamp)
                self.sim_clients()
                self.place("cuboid")
            elif name == CTRL:
                self.wait_controlling(since)
            elif name == GLANCE:
                self.glance = self.g.action_client(ExecuteGlance, "execute_glance", timeout=60)
            else:
                self.identify = self.g.action_client(IdentifyObject, "identify_object",
                                                     timeout=90)

    def sim_clients(self) -> None:
        """Fresh sim service clients (a SIGKILLed sim's endpoints linger in DDS)."""
        self.place_client = self.g.client(PlaceObject, "sim/place_object", timeout=30)
        self.reset_client = self.g.client(ResetSim, "sim/reset", timeout=30)

    # -- requests ----------------------------------------------------------------------------
    def place(self, obj: str, zone: str = "zone_1", tries: int = 3, each: float = 5.0) -> None:
        """sim/place_object, asked again (fresh client) if unanswered: a request sent while a
        restarted sim's service is still being matched is lost."""
        for i in range(tries):
            future = self.place_client.call_async(PlaceObject.Request(object=obj, zone=zone))
            end = time.monotonic() + each
            self.g.spin_until(lambda f=future, e=end: f.done() or time.monotonic() > e,
                              each + 5, "sim/place_object")
            if future.done():
                res = future.result()
                assert res.success, res.message
                return
            self.place_client.remove_pending_request(future)
            if i + 1 < tries:
                self.sim_clients()
        raise AssertionError(
            f"sim/place_object unanswered {tries} x {each:g} s: the sim receives nothing (after "
            "a SIGKILL and restart of the sim, seen once in 4 runs: Fast DDS shared-memory "
            "transport, eProsima/Fast-DDS#5053)")

    def reset_async(self):
        """Ask for sim/reset (objects kept); the future (the test spins)."""
        return self.reset_client.call_async(ResetSim.Request(clear_objects=False))

    def reset(self) -> None:
        res = self.g.call(self.reset_client, ResetSim.Request(clear_objects=False))
        assert res.success, res.message

    def send_glance(self, x: float = 0.0, phi: float = 0.0, zone: str = "zone_1"):
        return self.g.send_goal(self.glance, ExecuteGlance.Goal(zone=zone, x=x, phi=phi),
                                timeout=30)

    def glance_now(self, x: float = 0.0, phi: float = 0.0, timeout: float = 60.0):
        return self.g.run_action(self.glance, ExecuteGlance.Goal(zone="zone_1", x=x, phi=phi),
                                 timeout=timeout)[0]

    def send_identify(self, glances: int = 2, zone: str = "zone_1"):
        assert self.identify is not None
        return self.g.send_goal(self.identify,
                                IdentifyObject.Goal(zone=zone, num_glances=glances), timeout=30)

    def result_timed(self, handle, timeout: float):
        """Spin until the goal's result: (result, status, monotonic arrival time)."""
        future = handle.get_result_async()
        arrived: list[float] = []
        future.add_done_callback(lambda _f: arrived.append(time.monotonic()))
        self.g.spin_until(future.done, timeout, "the action result")
        self.g.spin_until(lambda: bool(arrived), 5, "the result callback")
        res = future.result()
        return res.result, res.status, arrived[0]

    # -- waiting -----------------------------------------------------------------------------
    def wait_phase(self, phase: int, since: float, timeout: float = 30.0) -> float:
        """Wait for a glance/state transition into `phase` after `since`; its arrival time."""
        self.g.spin_until(lambda: self.glance_states.first_after(
            since, lambda m: m.state == phase) is not None, timeout,
            f"glance state {phase}")
        return self.glance_states.first_after(since, lambda m: m.state == phase)[0]

    def settle(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        self.g.spin_until(lambda: time.monotonic() > end, seconds + 5, "time to pass")

    def wait_ctrl(self, pred, since: float, timeout: float, what: str) -> tuple[float, object]:
        self.g.spin_until(lambda: self.ctrl.first_after(since, pred) is not None, timeout, what)
        return self.ctrl.first_after(since, pred)

    def wait_controlling(self, since: float, timeout: float = 40.0) -> None:
        """After a controller (re)start at `since`: its state, stamped with a joint state it
        received (a new process is still discovering the driver for a while)."""
        self.wait_ctrl(lambda m: to_seconds(m.header.stamp) > 0.0, since, timeout,
                       "the restarted controller to receive joint states")

    def wait_new_driver(self, t_dead_stamp: float, timeout: float = 40.0) -> None:
        """After a driver restart: the new driver's states (clock from 0) reach us and the
        controller (its state stamped on the new clock)."""
        self.g.spin_until(lambda: self.joints.last is not None
                          and to_seconds(self.joints.last.header.stamp) < t_dead_stamp,
                          timeout, "joint states of the new driver")
        self.g.spin_until(lambda: self.ctrl.last is not None
                          and to_seconds(self.ctrl.last.header.stamp) < t_dead_stamp,
                          timeout, "the controller to see the new driver")

    # -- the arm -----------------------------------------------------------------------------
    def q_at(self, t: float) -> np.ndarray:
        """The measured joints last received at or before monotonic `t`."""
        before = [m for w, m in self.joints.items if w <= t]
        assert before, "no joint state before that time"
        return np.array(before[-1].position)

    def max_command_offset(self, t_fault: float, t_from: float) -> float:
        """Largest distance [rad] of a joint target commanded after `t_from` from the measured
        pose at the fault (`t_fault`): 0 when nothing was commanded, small for a hold."""
        q0 = self.q_at(t_fault)
        return max((float(np.abs(np.array(c.position) - q0).max())
                    for c in self.commands.after(t_from)), default=0.0)

    def max_joint_motion(self, t0: float, t1: float) -> float:
        """Largest joint displacement [rad] measured in (t0, t1] from the pose at t0."""
        q0 = self.q_at(t0)
        qs = [np.array(m.position) for m in self.joints.between(t0, t1)]
        return max((float(np.abs(q - q0).max()) for q in qs), default=0.0)
