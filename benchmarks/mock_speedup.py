"""One identification through the unchanged graph on the mock driver beside the MuJoCo sim.

  sim   sim_node (lockstep) + cartesian_controller_node + glance_node + ham_agent_node
  mock  mock_driver (lockstep) + the same three nodes, same parameters
Each identifies every object with the shipped 4-glance model (greedy poses); prints the answers
and the wall time per identification. speedup = sim seconds / mock seconds (the same
algorithm above the driver: the ratio is the cost of the physics and its sensors).

Run: .venv/bin/python benchmarks/mock_speedup.py   (needs `make build`)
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

from haptic_bringup.graph_harness import RosGraph  # noqa: E402
from haptic_bringup.graph_spec import share_dir  # noqa: E402
from haptic_msgs.action import IdentifyObject  # noqa: E402
from haptic_msgs.srv import PlaceObject  # noqa: E402

OBJECTS = ["cuboid", "prism", "half_cylinder", "house"]
STACK = [("cartesian_impedance_controller", "haptic_glance_controller",
          "cartesian_controller_node", "config/cartesian_impedance_controller.yaml"),
         ("glance_controller", "haptic_glance_controller", "glance_node",
          "config/glance_controller.yaml"),
         ("ham_agent", "ham_agent", "ham_agent_node", "config/ham_agent.yaml")]


def run(driver: str, glances: int, log_dir: Path) -> tuple[list[float], list[str]]:
    g = RosGraph(log_dir)
    try:
        if driver == "sim":
            g.start("haptic_sim", "haptic_sim", "sim_node",
                    params=[share_dir("haptic_sim") / "config/sim.yaml"],
                    parameters={"lockstep": True})
        else:
            g.start("mock_driver", "haptic_drivers", "mock_driver",
                    params=[share_dir("haptic_drivers") / "config/mock_driver.yaml"])
        for name, pkg, exe, cfg in STACK:
            g.start(name, pkg, exe, params=[share_dir(pkg) / cfg])
        place = g.client(PlaceObject, "sim/place_object", timeout=30)
        ident = g.action_client(IdentifyObject, "identify_object", timeout=30)
        times, labels = [], []
        for obj in OBJECTS:
            assert g.call(place, PlaceObject.Request(object=obj, zone="zone_1")).success
            t0 = time.perf_counter()
            res, _ = g.run_action(ident, IdentifyObject.Goal(zone="zone_1",
                                                             num_glances=glances), timeout=300)
            times.append(time.perf_counter() - t0)
            labels.append(res.label if res.success else f"failed: {res.message}")
        return times, labels
    finally:
        g.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--glances", type=int, default=4)
    args = parser.parse_args()
    sim_t, sim_l = run("sim", args.glances, Path("/tmp/haptic_glance_bench_mock/sim"))
    mock_t, mock_l = run("mock", args.glances, Path("/tmp/haptic_glance_bench_mock/mock"))
    print(f"{'object':14} {'sim':>14} {'s':>6}  {'mock':>14} {'s':>6}")
    for obj, a, ta, b, tb in zip(OBJECTS, sim_l, sim_t, mock_l, mock_t, strict=True):
        print(f"{obj:14} {a:>14} {ta:6.2f}  {b:>14} {tb:6.2f}")
    s, m = sum(sim_t) / len(sim_t), sum(mock_t) / len(mock_t)
    print(f"RESULT sim_s_per_identification={s:.3g} mock_s_per_identification={m:.3g} "
          f"speedup={s / m:.3g} glances={args.glances} "
          f"sim_right={sum(a == o for a, o in zip(sim_l, OBJECTS, strict=True))} "
          f"mock_right={sum(b == o for b, o in zip(mock_l, OBJECTS, strict=True))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
