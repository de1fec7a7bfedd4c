"""Glances per second over Ray beside the same glances over local workers.

  local  `collect_dataset --workers 2`: two robot stacks on this machine, each a graph and a
         dataset_collector process (haptic_bringup.workers)
  ray    `collect_dataset --ray ADDRESS --workers 2` on a two-node Ray cluster on this machine
         (ray.cluster_utils.Cluster, one CPU a node, everything on 127.0.0.1): two RobotStack
         actors, the rows dealt to them the same way, each row sent back to the driver
The same grid (objects x xs x phis), recorded from scratch each time, alternately
(local, ray, local, ray, ...). The rate of each run is measured from its part files' write
times: the glances of the rows written after the first one over the time from the first to
the last, so neither side's start-up (graphs, discovery, Ray's actors) counts, and what Ray
adds per row (the call, the row's way back, the scheduling) does.
ratio = ray glances/s / local glances/s (1.0: Ray costs nothing; the goal is >= 0.95).

Run: .venv/bin/python benchmarks/ray_scaling.py [--repeats 2] [--xs 3] [--phis 5]
Timing runs share the CPU: wrap them in `flock /tmp/haptic_bench.lock ...`.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if "haptic_bringup" not in os.environ.get("AMENT_PREFIX_PATH", ""):  # re-exec in the ROS env
    os.execv(str(REPO / "tools" / "ros_env.sh"),
             [str(REPO / "tools" / "ros_env.sh"), sys.executable, *sys.argv])

from haptic_bringup.cluster import LOOPBACK_ENV  # noqa: E402

os.environ.update(LOOPBACK_ENV)  # before Ray is imported: every socket on 127.0.0.1

from haptic_bringup.processes import resolve_executable  # noqa: E402
from haptic_common.machine import cpu_model  # noqa: E402


def record(cfg: Path, out: Path, extra: list[str], n_phi: int) -> dict[str, float]:
    cmd = [str(resolve_executable("haptic_bringup", "collect_dataset")), "--out", str(out),
           "--config", str(cfg), "--workers", "2", *extra]
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.monotonic() - t0
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{proc.stdout[-2000:]}{proc.stderr[-2000:]}")
    times = sorted(p.stat().st_mtime for p in out.parent.glob(f"{out.name}.parts/o*_x*.npz"))
    glances = (len(times) - 1) * n_phi
    return {"rate": glances / (times[-1] - times[0]), "wall": wall,
            "rows": len(times), "span": times[-1] - times[0]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=2, help="runs of each side")
    parser.add_argument("--xs", type=int, default=3, help="x values per object")
    parser.add_argument("--phis", type=int, default=5, help="phi values per x (one row)")
    args = parser.parse_args()
    import ray
    from ray.cluster_utils import Cluster

    work = Path(tempfile.mkdtemp(prefix="ray_scaling_"))
    cfg = work / "grid.yaml"
    cfg.write_text("dataset:\n  zone: zone_1\n  objects: [cuboid, prism, half_cylinder, house]\n"
                   f"  x: {{min: -0.6, max: 0.6, count: {args.xs}}}\n"
                   f"  phi_over_pi: {{min: -0.2, max: 0.2, count: {args.phis}}}\n")
    cluster = Cluster(initialize_head=True,
                      head_node_args={"num_cpus": 1, "include_dashboard": False})
    cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    runs: dict[str, list[dict[str, float]]] = {"local": [], "ray": []}
    try:
        for i in range(args.repeats):
            for side, extra in (("local", []), ("ray", ["--ray", cluster.address])):
                r = record(cfg, work / f"{side}{i}.h5", extra, args.phis)
                runs[side].append(r)
                print(f"{side:>5} run {i + 1}: {r['rows']} rows x {args.phis} glances, "
                      f"{r['rate']:.3f} glances/s after the first row ({r['span']:.1f} s), "
                      f"{r['wall']:.1f} s end to end", flush=True)
    finally:
        if ray.is_initialized():
            ray.shutdown()
        cluster.shutdown()
    local = statistics.median(r["rate"] for r in runs["local"])
    over = statistics.median(r["rate"] for r in runs["ray"])
    wall_l = statistics.median(r["wall"] for r in runs["local"])
    wall_r = statistics.median(r["wall"] for r in runs["ray"])
    print(f"CPU {cpu_model()}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; "
          f"median of {args.repeats}: local {local:.3f} glances/s, ray {over:.3f} glances/s; "
          f"end to end {wall_l:.1f} s vs {wall_r:.1f} s")
    print(f"RESULT ratio={over / local:.3f} ray_glances_per_s={over:.3f} "
          f"local_glances_per_s={local:.3f} wall_ratio={wall_l / wall_r:.3f} "
          f"stacks=2 rows={runs['local'][0]['rows']} phis={args.phis} repeats={args.repeats}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
