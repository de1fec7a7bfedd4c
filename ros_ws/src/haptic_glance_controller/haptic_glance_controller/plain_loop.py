"""One glance in a plain loop (no ROS): HapticSimulator + CartesianImpedanceController +
GlanceMachine, ticked exactly as the nodes tick them. The tests' reference and the benchmarks'
bare baseline."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from haptic_description.robot import default_robot

if TYPE_CHECKING:
    from .glance_machine import GlanceMachine, GlanceResult
    from .impedance_control import CartesianImpedanceController

PERIOD = float(default_robot().robot["cycle_time"])  # s: one joint-state cycle (robot.yaml)


class Simulator(Protocol):
    """What the loop needs of a simulator (haptic_sim.simulator.HapticSimulator has it)."""

    time: float
    timestep: float

    def wrench(self) -> tuple[np.ndarray, np.ndarray]: ...
    def tactile_image(self) -> np.ndarray: ...
    def sensor_pose(self) -> tuple[np.ndarray, np.ndarray]: ...
    def joint_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
    def set_command(self, q: Any, stiffness: Any = None, damping: Any = None) -> None: ...
    def step(self, n: int = 1) -> None: ...


@dataclass
class LoopResult:
    result: GlanceResult | None  # None when run with until_event
    image: np.ndarray | None  # tactile image of the captured (event) tick
    wrench_force: np.ndarray | None
    sensor_pos: np.ndarray | None
    peak_ft_contact: float  # max |F - F_free| over the whole glance, read every tick (N)
    sim_time: float  # s
    wall_time: float  # s
    commands: list[np.ndarray] = field(default_factory=list)  # joint targets sent, per tick


def run_glance(sim: Simulator, ctrl: CartesianImpedanceController,
               machine: GlanceMachine, zone: str, x: float, phi: float,
               max_time: float = 20.0, clock: Any = None,
               until_event: bool = False, command_lag: int = 0) -> LoopResult:
    """One glance as the nodes would run it, one tick per PERIOD (8 ms) of sim time.

    ``until_event`` returns at the end of Go Down, the pad still where the event stopped it
    (no Go Up: for renders and contact tests); ``result`` is then None.

    Order per tick: read sensors -> machine.on_tick (controller state of the last update) ->
    controller.set_target if asked -> controller.update (with the F/T force: the controller's
    own force stop) -> sim.set_command -> sim.step(period).
    ``clock(sim_time) -> now`` replaces the time source given to the machine (fake time).
    ``command_lag`` 1 applies the command computed on tick k from tick k+1 on (the first one
    also on tick 0): the schedule of a sim node run with ``lockstep_lag: 1``.
    """
    if command_lag not in (0, 1):
        raise ValueError(f"command_lag must be 0 or 1, got {command_lag}")
    from .impedance_control import State

    per = round(PERIOD / sim.timestep)
    clock = clock or (lambda t: t)
    w0, t0 = time.perf_counter(), sim.time
    ctrl.update(sim.joint_state()[0], sim.time, sim.time, sim.wrench()[0])
    req = machine.start(zone, x, phi, clock(sim.time))
    ctrl.set_target(req.pos, req.quat, req.limits, req.stiffness, req.damping,
                    req.deviation_threshold, now=sim.time)
    f_free = None
    image = force = pos = None
    peak = 0.0
    event = None
    commands = []
    pending = None  # command_lag 1: the command computed on the previous tick
    while sim.time - t0 < max_time:
        f = sim.wrench()[0]
        img = sim.tactile_image()
        st = ctrl.status()
        action = machine.on_tick(clock(sim.time), st.state, float(img.max()), f, event,
                                 st.target_pos)
        if f_free is None and machine.phase.name == "GO_DOWN":
            f_free = f.copy()
        if f_free is not None:
            peak = max(peak, float(np.linalg.norm(f - f_free)))
        if action.capture:
            image, force, pos = img.copy(), f.copy(), sim.sensor_pose()[0]
        if action.stop:
            ctrl.stop("glance aborted")
        if action.result is not None:
            break
        if until_event and machine.phase.name == "GO_UP":
            return LoopResult(None, image, force, pos, peak, sim.time - t0,
                              time.perf_counter() - w0, commands)
        if action.motion is not None:
            m = action.motion
            ctrl.set_target(m.pos, m.quat, m.limits, m.stiffness, m.damping,
                            m.deviation_threshold, now=sim.time,
                            max_contact_force=m.max_contact_force)
        cmd = ctrl.update(sim.joint_state()[0], sim.time, sim.time, f)
        event = None
        if cmd is not None:
            apply = cmd if command_lag == 0 or pending is None else pending
            sim.set_command(apply.q, apply.stiffness, apply.damping)
            pending = cmd
            event = cmd.event
            commands.append(cmd.q)
        if ctrl.state == State.ERROR:
            pass  # the machine sees it next tick
        sim.step(per)
    else:
        raise AssertionError(f"glance did not finish in {max_time} s (phase {machine.phase})")
    return LoopResult(machine.result, image, force, pos, peak, sim.time - t0,
                      time.perf_counter() - w0, commands)
