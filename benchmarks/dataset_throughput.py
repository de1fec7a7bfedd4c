"""Dataset recording throughput through the graph: `collect_dataset --workers 1` beside
`--workers 2` on the same fixed subset of the paper's grid.

Each run is the real command (robot stacks in leased ROS domains, dataset_collector nodes,
part files, assembly) on a small dataset YAML whose grid is a subset of the installed one
(default: all 4 objects, x in {-0.25, +0.25}, 9 of the 41 phi values: 72 glances, 8 rows).
glances/s is measured over the recording window (first row started .. last row written, from
the part files), so the stacks' start-up is left out; the projection for the full dataset
(6724 glances) adds the run's fixed cost once ("fixed s": start-up, assembly, shutdown).
Glances differ in cost by pose and object, so the subset's rate estimates the full grid's.

Run: .venv/bin/python benchmarks/dataset_throughput.py [--x-count 2 --phi-count 9]
     (needs `make build`; wrap in `flock /tmp/haptic_bench.lock` beside other timings)
"""

from __future__ import annotations

import argparse
import json
import math
import os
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

import numpy as np  # noqa: E402
from haptic_bringup.processes import resolve_executable  # noqa: E402
from haptic_bringup.provenance import provenance_diff  # noqa: E402
from haptic_dataset.dataset import DatasetSpec, load_dataset, load_row  # noqa: E402


def subset_config(full: DatasetSpec, x_lim: float, x_count: int, phi_count: int) -> str:
    x = np.linspace(-x_lim, x_lim, x_count)
    phi = np.linspace(-0.3, 0.3, phi_count)
    for name, vals, grid in (("x", x, full.x), ("phi", phi * math.pi, full.phi)):
        off = [v for v in vals if np.min(np.abs(np.asarray(grid) - v)) > 1e-9]
        if off:
            raise SystemExit(f"subset {name} values {off} are not on the installed grid")
    return ("dataset:\n"
            f"  zone: {full.zone}\n"
            f"  objects: [{', '.join(full.objects)}]\n"
            f"  x: {{min: {-x_lim}, max: {x_lim}, count: {x_count}}}\n"
            f"  phi_over_pi: {{min: -0.3, max: 0.3, count: {phi_count}}}\n"
            f"  seed: {full.seed}\n")


def record(cfg: Path, out: Path, workers: int) -> dict:
    cmd = [str(resolve_executable("haptic_bringup", "collect_dataset")), "--out", str(out),
           "--config", str(cfg), "--workers", str(workers)]
    t0 = time.monotonic()
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
    wall = time.monotonic() - t0
    if run.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({run.returncode}):\n{run.stdout}\n"
                         f"{run.stderr[-3000:]}")
    spec = DatasetSpec.load(cfg)
    parts = out.with_name(out.name + ".parts")
    starts, ends = [], []
    for path in parts.glob("o*_x*.npz"):
        row = load_row(path, spec)
        ends.append(path.stat().st_mtime)
        starts.append(path.stat().st_mtime - row.wall_time)
    window = max(ends) - min(starts)
    ds = load_dataset(out, expect=spec)
    prov = json.loads((parts / "manifest.json").read_text())["provenance"]
    return {"provenance": prov, "workers": workers, "glances": ds.size, "wall_s": wall,
            "window_s": window,
            "startup_s": max(wall - window, 0.0), "gps": ds.size / window,
            "outcome": ds.outcome, "counts": ds.outcome_counts(),
            "line": run.stdout.strip().splitlines()[-1]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--x-lim", type=float, default=0.25, help="subset x in [-LIM, LIM]")
    parser.add_argument("--x-count", type=int, default=2, help="x values of the subset")
    parser.add_argument("--phi-count", type=int, default=9,
                        help="phi values of the subset (on the 41-value grid: 2, 3, 5, 9, 11, "
                             "21 or 41)")
    parser.add_argument("--keep", action="store_true", help="keep the recorded files")
    args = parser.parse_args()
    full = DatasetSpec.load()
    tmp = Path(tempfile.mkdtemp(prefix="haptic_bench_dataset_"))
    cfg = tmp / "subset.yaml"
    cfg.write_text(subset_config(full, args.x_lim, args.x_count, args.phi_count))
    sub = DatasetSpec.load(cfg)
    print(f"subset: {sub.size} glances ({' x '.join(map(str, sub.shape))}: objects "
          f"{', '.join(sub.objects)}; x {[round(v, 3) for v in sub.x]}; {len(sub.phi)} phi "
          f"from -0.3 pi to 0.3 pi) of the full {full.size}", flush=True)
    load = os.getloadavg()[0]
    runs = []
    try:
        for w in (1, 2):
            r = record(cfg, tmp / f"w{w}.h5", w)
            print(f"  workers {w}: {r['line']}", flush=True)
            runs.append(r)
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)
    print(f"{'workers':>7} {'glances':>7} {'wall s':>7} {'fixed s':>7} {'record s':>8} "
          f"{'glances/s':>9} {'full min':>8}  outcomes")
    for r in runs:
        r["full_min"] = (full.size / r["gps"] + r["startup_s"]) / 60.0
        print(f"{r['workers']:>7} {r['glances']:>7} {r['wall_s']:7.1f} {r['startup_s']:7.1f} "
              f"{r['window_s']:8.1f} {r['gps']:9.3f} {r['full_min']:8.1f}  {r['counts']}")
    w1, w2 = runs
    same = int((w1["outcome"] == w2["outcome"]).sum())
    diff = provenance_diff(w1["provenance"], w2["provenance"])
    if diff:  # someone edited the code or config between the runs: not the same glances
        print(f"WARNING: the two runs were recorded with different code/config: {'; '.join(diff)}")
    print(f"RESULT workers1_glances_per_s={w1['gps']:.3g} workers2_glances_per_s={w2['gps']:.3g} "
          f"ratio={w2['gps'] / w1['gps']:.3g} projected_full_min_w1={w1['full_min']:.3g} "
          f"projected_full_min_w2={w2['full_min']:.3g} glances={w1['glances']} "
          f"same_outcome={same} same_provenance={int(not diff)} cpus={os.cpu_count()} "
          f"loadavg_before={load:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
