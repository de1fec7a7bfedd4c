"""Real-time factor of the haptic_sim node beside a bare mj_step loop on the same model.

Runs in free motion (arm holding a pose in the air) and in contact (pad pressed on the cuboid),
each for the same sim/wall budget:
  bare       `mujoco.mj_step` once per 1 ms step, all sensors every step (the plain loop)
  bare_same  the same work the node does per state period (sim.yaml), without ROS (mj_steps with
             sensors evaluated in the last step only), to separate ROS cost from decimation
  node       the real sim_node process at real_time_factor 0, publishing at its YAML rates;
             its sim time is read from /clock by this process over a wall-clock window
ratio = node / bare (the headline figure); ratio_ros = node / bare_same.

Run: .venv/bin/python benchmarks/sim_rtf.py   (needs the built workspace: `make build`)
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if "haptic_bringup" not in os.environ.get("AMENT_PREFIX_PATH", ""):  # re-exec in the ROS env
    os.execv(str(REPO / "tools" / "ros_env.sh"),
             [str(REPO / "tools" / "ros_env.sh"), sys.executable, *sys.argv])

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402
from haptic_bringup.graph_harness import RosGraph  # noqa: E402
from haptic_common.messages import to_seconds  # noqa: E402
from haptic_common.zones import zone_sensor_pose  # noqa: E402
from haptic_description.kinematics import Kinematics  # noqa: E402
from haptic_msgs.msg import JointImpedanceCommand  # noqa: E402
from haptic_msgs.srv import PlaceObject  # noqa: E402
from haptic_sim.simulator import HapticSimulator  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

ZONE, PRESS_DEPTH = "zone_1", 0.002
_SIM_YAML = REPO / "ros_ws" / "src" / "haptic_sim" / "config" / "sim.yaml"
_STATE_RATE = yaml.safe_load(_SIM_YAML.read_text())["haptic_sim"]["ros__parameters"]["state_rate"]
STEPS_PER_STATE = round(1.0 / _STATE_RATE / 0.001)  # world.yaml timestep: 1 ms


def pose_targets(sim: HapticSimulator) -> dict[str, np.ndarray]:
    """Joint targets: free (15 cm above the empty zone) and contact (2 mm into the cuboid)."""
    kin = Kinematics(sim.model)
    zone = sim.config.zones[ZONE]
    top = sim.config.objects["cuboid"].height
    free, _ = kin.ik_matrix(zone_sensor_pose(zone, 0.0, 0.0, 0.15), sim.home)
    above, _ = kin.ik_matrix(zone_sensor_pose(zone, 0.0, 0.0, top + 0.02), free)
    press, _ = kin.ik_matrix(zone_sensor_pose(zone, 0.0, 0.0, top - PRESS_DEPTH), above)
    return {"free": free, "above": above, "contact": press}


def settle(sim: HapticSimulator, targets: dict[str, np.ndarray], case: str) -> None:
    sim.reset()
    sim.place_object("cuboid" if case == "contact" else None, ZONE)
    for key in (["free", "above", "contact"] if case == "contact" else ["free"]):
        sim.set_command(targets[key])
        sim.step(1500)


def bare_rtf(case: str, seconds: float, same_work: bool) -> tuple[float, float]:
    """(real-time factor, max taxel) of a plain loop over `seconds` of wall time."""
    sim = HapticSimulator()
    settle(sim, pose_targets(sim), case)
    m, d = sim.model, sim.data
    t0_sim, t0, n = d.time, time.perf_counter(), 0
    while time.perf_counter() - t0 < seconds:
        if same_work:
            sim.step(STEPS_PER_STATE)
            n += STEPS_PER_STATE
        else:
            for _ in range(100):
                mujoco.mj_step(m, d)
            n += 100
    wall = time.perf_counter() - t0
    return (d.time - t0_sim) / wall, float(sim.tactile_image().max())


def node_rtf(case: str, seconds: float, log_dir: Path) -> float:
    graph = RosGraph(log_dir / case)
    try:
        graph.start("haptic_sim", "haptic_sim", "sim_node")
        latest = [0.0]
        # best effort: the observer must not make the node's writer wait for acknowledgements
        graph.node.create_subscription(
            Clock, "/clock", lambda m: latest.__setitem__(0, to_seconds(m.clock)),
            QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        pub = graph.node.create_publisher(JointImpedanceCommand, "joint_impedance_command", 10)
        place = graph.client(PlaceObject, "sim/place_object", timeout=30)
        graph.spin_until(lambda: latest[0] > 0 and pub.get_subscription_count() > 0, 30, "sim")
        if case == "contact":
            assert graph.call(place, PlaceObject.Request(object="cuboid", zone=ZONE)).success
        targets = pose_targets(HapticSimulator())
        for key in (["free", "above", "contact"] if case == "contact" else ["free"]):
            end, deadline = latest[0] + 1.5, time.monotonic() + 60
            while latest[0] < end:  # stream like a controller would, at a low rate
                if time.monotonic() > deadline:
                    raise RuntimeError(f"sim time stuck at {latest[0]} s")
                pub.publish(JointImpedanceCommand(position=targets[key].tolist()))
                graph.executor.spin_once(timeout_sec=0.01)
        t0_sim, t0 = latest[0], time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            graph.executor.spin_once(timeout_sec=0.05)
        return (latest[0] - t0_sim) / (time.perf_counter() - t0)
    finally:
        graph.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="wall time per measurement")
    args = parser.parse_args()
    log_dir = Path(os.environ.get("TMPDIR", "/tmp")) / "haptic_glance_bench_sim_rtf"
    print(f"{'case':8} {'bare':>8} {'bare_same':>10} {'node':>8} {'ratio':>7} {'ratio_ros':>10}")
    results: dict[str, float] = {}
    for case in ("free", "contact"):
        bare, max_taxel = bare_rtf(case, args.seconds, same_work=False)
        same, _ = bare_rtf(case, args.seconds, same_work=True)
        node = node_rtf(case, args.seconds, log_dir)
        results.update({f"{case}_bare": bare, f"{case}_bare_same": same, f"{case}_node": node,
                        f"{case}_ratio": node / bare, f"{case}_ratio_ros": node / same})
        print(f"{case:8} {bare:8.1f} {same:10.1f} {node:8.1f} {node / bare:7.2f} "
              f"{node / same:10.2f}   (max taxel {max_taxel:.2f})")
    results["ratio"] = min(results["free_ratio"], results["contact_ratio"])
    print("RESULT " + " ".join(f"{k}={v:.3g}" for k, v in results.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
