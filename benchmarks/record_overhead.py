"""Glances per second through the graph with the session recorder on beside off, and MB/min.

  off  sim_node (lockstep) + cartesian_controller_node + glance_node, glances as action goals
  on   the same graph and glances with `bag_record` recording every topic (MCAP, zstd)
Runs alternate off/on `--rounds` times (this machine's speed drifts between runs), the same
poses each time; ratio = on glances/s / off glances/s (goal >= 0.9). Then one `make demo`
session (`haptic_launch demo --record`) gives the bag's MB per minute of session.

Run: .venv/bin/python benchmarks/record_overhead.py   (needs `make build`)
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if "haptic_bringup" not in os.environ.get("AMENT_PREFIX_PATH", ""):  # re-exec in the ROS env
    os.execv(str(REPO / "tools" / "ros_env.sh"),
             [str(REPO / "tools" / "ros_env.sh"), sys.executable, *sys.argv])

sys.path.insert(0, str(REPO / "benchmarks"))
from glance_throughput import ZONE, poses  # noqa: E402
from haptic_bag.bag_reader import summarize  # noqa: E402
from haptic_bringup.graph_harness import RosGraph  # noqa: E402
from haptic_bringup.processes import resolve_executable  # noqa: E402
from haptic_msgs.action import ExecuteGlance  # noqa: E402
from haptic_msgs.srv import PlaceObject  # noqa: E402


def run(glances, log_dir: Path, bag: Path | None) -> tuple[float, int]:
    """Seconds for the glances (and the recorded message count, 0 when off)."""
    g = RosGraph(log_dir)
    try:
        if bag is not None:
            g.start("bag_recorder",
                    cmd=[str(resolve_executable("haptic_bag", "bag_record")), "-o", str(bag)])
        g.start_glance_stack()
        glance = g.action_client(ExecuteGlance, "execute_glance", timeout=30)
        place = g.client(PlaceObject, "sim/place_object", timeout=30)
        time.sleep(2.0)  # the controller sees joint states; the recorder finds the topics
        t0 = time.perf_counter()
        for obj, x, phi in glances:
            assert g.call(place, PlaceObject.Request(object=obj, zone=ZONE)).success
            g.run_action(glance, ExecuteGlance.Goal(zone=ZONE, x=x, phi=phi), timeout=120)
        elapsed = time.perf_counter() - t0
        if bag is not None:
            g.stop("bag_recorder")
            return elapsed, summarize(bag).message_count
        return elapsed, 0
    finally:
        g.close()


def demo_session(out: Path) -> tuple[float, float, int]:
    """(session minutes, bag MB, messages) of one recorded demo."""
    proc = subprocess.run([str(resolve_executable("haptic_bringup", "haptic_launch")), "demo",
                           "--record", str(out)], capture_output=True, text=True, timeout=900)
    match = re.search(r"^BAG (.+)$", proc.stdout, re.MULTILINE)
    if proc.returncode != 0 or not match:
        raise RuntimeError(f"demo failed ({proc.returncode}):\n{proc.stdout[-3000:]}")
    summary = summarize(match.group(1))
    return summary.duration_s / 60, summary.size_bytes / 1e6, summary.message_count


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--glances", type=int, default=8)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--no-demo", action="store_true", help="skip the MB/min demo session")
    args = parser.parse_args()
    glances = poses(args.glances)
    tmp = Path(tempfile.mkdtemp(prefix="haptic_record_bench_"))
    t_off = t_on = 0.0
    messages = 0
    try:
        for k in range(args.rounds):
            off, _ = run(glances, tmp / f"off{k}", None)
            on, n = run(glances, tmp / f"on{k}", tmp / f"bag{k}")
            t_off, t_on, messages = t_off + off, t_on + on, messages + n
            print(f"round {k}: off {len(glances) / off:.3f} glances/s, "
                  f"on {len(glances) / on:.3f} glances/s ({n} messages recorded)", flush=True)
        total = len(glances) * args.rounds
        minutes = mb = 0.0
        demo_msgs = 0
        if not args.no_demo:
            minutes, mb, demo_msgs = demo_session(tmp / "demo")
            print(f"demo session: {minutes * 60:.1f} s, {mb:.2f} MB, {demo_msgs} messages",
                  flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    on_gps, off_gps = total / t_on, total / t_off
    mb_min = f"{mb / minutes:.3g}" if minutes else "nan"
    print(f"RESULT record_on_glances_per_s={on_gps:.3g} record_off_glances_per_s={off_gps:.3g} "
          f"ratio={on_gps / off_gps:.3g} glances={total} "
          f"recorded_msgs_per_glance={messages / total:.0f} demo_mb_per_min={mb_min} "
          f"demo_msgs={demo_msgs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
