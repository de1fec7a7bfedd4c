"""Haptic glances per second through the node graph beside the same glances in a bare loop.

  graph  sim_node (lockstep) + cartesian_controller_node + glance_node as separate processes,
         glances requested as execute_glance action goals (what the collector and agent do)
  bare   the same simulator, control core (trajectory, IK, deviation and force stops) and
         state machine ticked in one plain Python loop (haptic_glance_controller.plain_loop),
         no ROS, on the glance graph's command schedule (its sim's `lockstep_lag`: the
         command answering state k applied from k+1 on): the algorithm the graph runs, so the
         ratio shows only the graph's cost
Same poses on the same objects in both; prints the outcome, peak pad force and sim time per
glance. ratio = graph glances/s / bare glances/s; ms_per_cycle = wall per 8 ms control cycle.
Where a glance's sim time goes (bare loop, mean per glance): each phase, and for To Pos and
Go Up the planned trajectory's duration; the rest is the settle to REACHED (1 mm, 0.01 rad,
1 cm/s) and, in To Pos, the settle_time before the tare.

Run: .venv/bin/python benchmarks/glance_throughput.py   (needs `make build`)
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if "haptic_bringup" not in os.environ.get("AMENT_PREFIX_PATH", ""):  # re-exec in the ROS env
    os.execv(str(REPO / "tools" / "ros_env.sh"),
             [str(REPO / "tools" / "ros_env.sh"), sys.executable, *sys.argv])

import numpy as np  # noqa: E402
from haptic_bringup.graph_harness import DDS_UDP_ONLY, RosGraph  # noqa: E402
from haptic_description.kinematics import Kinematics  # noqa: E402
from haptic_glance_controller.glance_machine import GlanceMachine, Outcome  # noqa: E402
from haptic_glance_controller.impedance_control import CartesianImpedanceController  # noqa: E402
from haptic_glance_controller.plain_loop import PERIOD, run_glance  # noqa: E402
from haptic_msgs.action import ExecuteGlance  # noqa: E402
from haptic_msgs.srv import PlaceObject  # noqa: E402
from haptic_sim.simulator import HapticSimulator  # noqa: E402

ZONE = "zone_1"


def poses(n: int) -> list[tuple[str, float, float]]:
    """n glances cycling over the objects on a fixed pseudo-random set of (x, phi)."""
    rng = np.random.default_rng(0)
    objs = ["cuboid", "prism", "half_cylinder", "house"]
    return [(objs[i % 4], float(rng.uniform(-0.6, 0.6)), float(rng.uniform(-0.2, 0.2) * math.pi))
            for i in range(n)]


def graph_lag() -> int:
    """The glance graph's sim `lockstep_lag` (haptic_bringup graphs/glance.yaml)."""
    from haptic_bringup.graph_spec import load_graph

    sim = next(n for n in load_graph("glance").nodes if n.name == "haptic_sim")
    return int(sim.parameters.get("lockstep_lag", 0))


def bare(glances: list[tuple[str, float, float]], lag: int
         ) -> tuple[float, list[tuple[str, float, float]], dict[str, float]]:
    sim = HapticSimulator()
    kin = Kinematics.from_description()
    ctrl = CartesianImpedanceController(kin)
    machine = GlanceMachine(None, sim.config.zones)
    planned: list[float] = []  # the trajectory duration of every motion the machine sends
    set_target = ctrl.set_target

    def planning_set_target(*a, **kw) -> float:
        planned.append(set_target(*a, **kw))
        return planned[-1]

    ctrl.set_target = planning_set_target
    out, phases = [], []
    t0 = time.perf_counter()
    for obj, x, phi in glances:
        sim.place_object(obj, ZONE)
        planned.clear()
        r = run_glance(sim, ctrl, machine, ZONE, x, phi, command_lag=lag)
        g = r.result
        out.append((Outcome(g.outcome).name, g.peak_force, r.sim_time))
        phases.append((g.to_pos_duration, planned[0], g.go_down_duration, g.go_up_duration,
                       planned[-1]))
    keys = ("to_pos_s", "to_pos_planned_s", "go_down_s", "go_up_s", "go_up_planned_s")
    return time.perf_counter() - t0, out, dict(zip(keys, np.mean(phases, axis=0), strict=True))


def _s(d) -> float:
    return d.sec + d.nanosec * 1e-9


def graph(glances: list[tuple[str, float, float]], log_dir: Path, transport: str = "shm"
          ) -> tuple[float, list[tuple[str, float, float]]]:
    g = RosGraph(log_dir, env=DDS_UDP_ONLY if transport == "udp" else None)
    try:
        g.start_glance_stack()
        glance = g.action_client(ExecuteGlance, "execute_glance", timeout=30)
        place = g.client(PlaceObject, "sim/place_object", timeout=30)
        time.sleep(1.0)  # let the controller see joint states
        out = []
        t0 = time.perf_counter()
        for obj, x, phi in glances:
            assert g.call(place, PlaceObject.Request(object=obj, zone=ZONE)).success
            res, _ = g.run_action(glance, ExecuteGlance.Goal(zone=ZONE, x=x, phi=phi),
                                  timeout=120)
            sim_s = _s(res.to_pos_duration) + _s(res.go_down_duration) + _s(res.go_up_duration)
            out.append((Outcome(res.outcome).name, res.peak_force, sim_s))
        return time.perf_counter() - t0, out
    finally:
        g.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--glances", type=int, default=12)
    parser.add_argument("--transport", choices=("shm", "udp"), default="shm",
                        help="the graph's Fast DDS transport: shm = what the launcher gets "
                             "(LOCALHOST discovery: shared memory + UDP), udp = UDPv4 on "
                             "loopback only (haptic_bringup/config/udp_loopback.xml)")
    args = parser.parse_args()
    glances = poses(args.glances)
    lag = graph_lag()
    t_bare, r_bare, phase = bare(glances, lag)
    t_graph, r_graph = graph(glances, Path("/tmp/haptic_glance_bench_glance"), args.transport)
    print(f"{'object':14} {'x':>6} {'phi/pi':>7}  {'graph':>10} {'peak N':>7} {'sim s':>6}  "
          f"{'bare':>10} {'peak N':>7} {'sim s':>6}")
    for (obj, x, phi), (og, fg, sg), (ob, fb, sb) in zip(glances, r_graph, r_bare, strict=True):
        print(f"{obj:14} {x:+6.2f} {phi / math.pi:+7.3f}  {og:>10} {fg:7.2f} {sg:6.2f}  "
              f"{ob:>10} {fb:7.2f} {sb:6.2f}")
    gps_graph, gps_bare = len(glances) / t_graph, len(glances) / t_bare
    ok = [f for o, f, _ in r_graph if o == "SUCCESS"]
    ok_bare = [f for o, f, _ in r_bare if o == "SUCCESS"]
    same = sum(a[0] == b[0] for a, b in zip(r_graph, r_bare, strict=True))
    cycles = sum(s for *_, s in r_graph) / PERIOD
    print(f"command lag {lag} cycle(s) in both (glance graph's lockstep_lag)")
    print("bare loop, mean per glance: " + ", ".join(f"{k} {v:.2f}" for k, v in phase.items()))
    print(f"RESULT graph_glances_per_s={gps_graph:.3g} bare_glances_per_s={gps_bare:.3g} "
          f"ratio={gps_graph / gps_bare:.3g} glances={len(glances)} lockstep_lag={lag} "
          f"transport={args.transport} "
          f"sim_s_per_glance={cycles * PERIOD / len(glances):.3g} "
          f"graph_ms_per_cycle={t_graph / cycles * 1e3:.3g} "
          f"bare_ms_per_cycle={t_bare / (sum(s for *_, s in r_bare) / PERIOD) * 1e3:.3g} "
          f"success={len(ok)} success_bare={len(ok_bare)} same_outcome_as_bare={same} "
          f"peak_force_success_median={np.median(ok) if ok else float('nan'):.3g} "
          f"peak_force_max={max(f for _, f, _ in r_graph):.3g} "
          f"peak_force_max_bare={max(f for _, f, _ in r_bare):.3g} "
          f"to_pos_settle_s={phase['to_pos_s'] - phase['to_pos_planned_s']:.3g} "
          f"go_up_settle_s={phase['go_up_s'] - phase['go_up_planned_s']:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
