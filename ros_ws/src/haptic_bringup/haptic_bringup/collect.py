"""`collect_dataset`: record the cached 41 x 41 x 4 haptic-glance dataset through the graph.

    collect_dataset --out data/haptic_glances.h5 [--workers 2]

Starts `--workers` copies of the robot stack (graph `glance`: sim + Cartesian controller +
glance controller), each in its own leased ROS_DOMAIN_ID with a `dataset_collector` node,
shares the grid's rows among them, shows one progress bar (rate, ETA), and assembles the
part files into one HDF5 file with its metadata. Interrupted (Ctrl-C, SIGKILL, a crash), the
same command continues from the rows already on disk (`<out>.parts/`). Logs of every process
are in `<out>.parts/logs/`.
"""

from __future__ import annotations

import argparse
import datetime as dt
import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from ham_agent.dataset import DatasetError, DatasetSpec, assemble, load_dataset, part_path

VERSION = "ham_agent collect_dataset 1"
SOURCES = {  # files whose content defines the data (hashed into the metadata)
    "haptic_description": ["description/lwr4_myrmex.xml", "config/robot.yaml"],
    "haptic_common": ["config/zones.yaml"],
    "haptic_sim": ["config/world.yaml", "config/sim.yaml"],
    "haptic_glance_controller": ["config/cartesian_impedance_controller.yaml",
                                 "config/glance_controller.yaml"],
    "haptic_bringup": ["graphs/glance.yaml"],
}


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def provenance() -> dict:
    """Versions and content hashes of everything that shapes the recorded data."""
    import mujoco
    import numpy as np

    from .graph_spec import share_dir

    files = {}
    for pkg, rels in SOURCES.items():
        for rel in rels:
            p = share_dir(pkg) / rel
            files[f"{pkg}/{rel}"] = _sha(p) if p.is_file() else "missing"
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).resolve().parent, timeout=5).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        commit = ""
    return {"collector": VERSION, "git_commit": commit or "unknown",
            "mujoco": mujoco.__version__, "numpy": np.__version__, "python": sys.version.split()[0],
            "source_sha256": files}


class Worker:
    """One robot stack + one collector in a leased domain."""

    def __init__(self, k: int, rows: list[tuple[int, int]], args, parts: Path) -> None:
        from .processes import DomainLease, resolve_executable, spawn

        self.k, self.rows, self.done = k, rows, 0
        self.lease = DomainLease()
        env = {**os.environ, "ROS_DOMAIN_ID": str(self.lease.domain_id),
               "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONUNBUFFERED": "1",
               "RCUTILS_COLORIZED_OUTPUT": "0"}
        logs = parts / "logs"
        logs.mkdir(parents=True, exist_ok=True)
        self.graph_log = open(logs / f"worker{k}_graph.log", "a")  # noqa: SIM115
        self.graph = spawn([str(resolve_executable("haptic_bringup", "haptic_launch")),
                            args.graph], env=env, stdout=self.graph_log)
        cmd = [str(resolve_executable("ham_agent", "dataset_collector")), "--parts", str(parts),
               "--rows", ",".join(f"{o}:{i}" for o, i in rows), "--timeout", str(args.timeout)]
        if args.config:
            cmd += ["--config", str(args.config)]
        self.log_path = logs / f"worker{k}_collector.log"
        self.proc = spawn(cmd, env=env)
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        with open(self.log_path, "a") as log:
            for line in self.proc.stdout:
                if line.startswith("PROGRESS "):
                    self.done = int(line.split()[1])
                else:
                    log.write(line)
                    log.flush()

    def stop(self) -> None:
        from .processes import stop

        stop([self.proc, self.graph], grace_s=5.0)
        self.thread.join(timeout=2.0)
        self.graph_log.close()
        self.lease.release()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="collect_dataset", description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="data/haptic_glances.h5", help="HDF5 file to write")
    parser.add_argument("--parts", default=None, help="part files (default: OUT.parts)")
    parser.add_argument("--config", default=None, help="dataset YAML (default: installed)")
    parser.add_argument("--workers", type=int, default=2, help="parallel robot stacks")
    parser.add_argument("--graph", default="glance", help="robot-stack graph to start")
    parser.add_argument("--timeout", type=float, default=90.0, help="s per service call")
    args = parser.parse_args(argv)
    out = Path(args.out)
    parts = Path(args.parts) if args.parts else out.with_name(out.name + ".parts")
    try:
        spec = DatasetSpec.load(args.config)
        if args.workers < 1:
            raise DatasetError("--workers must be >= 1")
        _check_manifest(parts, spec)
    except (DatasetError, OSError) as exc:
        print(f"collect_dataset: error: {exc}", file=sys.stderr)
        return 2
    todo = [r for r in spec.rows() if not part_path(parts, *r).is_file()]
    n_phi = len(spec.phi)
    print(f"collect_dataset: {spec.size} glances ({' x '.join(map(str, spec.shape))}) in "
          f"{spec.zone}; {len(spec.rows()) - len(todo)}/{len(spec.rows())} rows on disk "
          f"in {parts}", flush=True)
    t0 = time.monotonic()
    if todo:
        code = _run_workers(todo, n_phi, args, parts)
        if code:
            return code
    wall = time.monotonic() - t0
    try:
        meta = _metadata(parts, wall, args.workers, len(todo) * n_phi)
        assemble(parts, spec, out, meta)
        ds = load_dataset(out, expect=spec)
    except DatasetError as exc:
        print(f"collect_dataset: error: {exc}", file=sys.stderr)
        return 1
    rate = len(todo) * n_phi / wall if todo and wall > 0 else 0.0
    print(f"collect_dataset: wrote {out} ({out.stat().st_size / 1e6:.2f} MB, {ds.size} entries)"
          f"; this run {len(todo) * n_phi} glances in {wall:.0f} s ({rate:.2f} glances/s); "
          f"outcomes {ds.outcome_counts()}", flush=True)
    return 0


def _check_manifest(parts: Path, spec: DatasetSpec) -> None:
    """A parts directory belongs to one spec: resuming with another grid would mix data."""
    path = parts / "manifest.json"
    if path.is_file():
        have = json.loads(path.read_text()).get("fingerprint")
        if have != spec.fingerprint():
            raise DatasetError(f"{parts} holds rows of another grid/object set "
                               f"({have} != {spec.fingerprint()}): use another --out or "
                               "delete it")
        return
    parts.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"fingerprint": spec.fingerprint(), "spec": spec.__dict__,
                                "started": _now()}, indent=1, default=list))


def _run_workers(todo, n_phi: int, args, parts: Path) -> int:
    from tqdm import tqdm

    n = min(args.workers, len(todo))
    workers: list[Worker] = []
    stop_reason: list[str] = []

    def on_signal(signum, _frame) -> None:
        stop_reason.append(signal.Signals(signum).name)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        for k in range(n):
            workers.append(Worker(k, todo[k::n], args, parts))
        bar = tqdm(total=len(todo) * n_phi, unit="glance", smoothing=0.05, dynamic_ncols=True)
        while not stop_reason:
            bar.update(sum(w.done for w in workers) - bar.n)
            codes = [w.proc.poll() for w in workers]
            failed = [w for w, c in zip(workers, codes, strict=True) if c not in (None, 0)]
            if failed:
                w = failed[0]
                tail = w.log_path.read_text()[-2000:] if w.log_path.exists() else ""
                bar.close()
                print(f"collect_dataset: worker {w.k} failed (exit {w.proc.returncode}); "
                      f"rows on disk are kept, rerun to resume. Log {w.log_path}:\n{tail}",
                      file=sys.stderr)
                return 1
            if all(c == 0 for c in codes):
                break
            time.sleep(0.2)
        bar.close()
        if stop_reason:
            print(f"collect_dataset: {stop_reason[0]}: stopped; rerun the same command to "
                  "resume", file=sys.stderr)
            return 130
        return 0
    finally:
        for w in workers:
            w.stop()
        for s, h in old.items():
            signal.signal(s, h)


def _metadata(parts: Path, wall: float, workers: int, glances: int) -> dict:
    info_path = parts / "sim_info.json"
    manifest = json.loads((parts / "manifest.json").read_text())
    return {**provenance(), "created": _now(), "started": manifest.get("started"),
            "simulator": json.loads(info_path.read_text()) if info_path.is_file() else {},
            "recorded_through": "execute_glance service of the ROS 2 graph "
                                "(glance controller -> Cartesian controller -> haptic_sim)",
            "failed_glances": "stored with their outcome and an all-zero pressure image",
            "last_run": {"wall_s": round(wall, 1), "workers": workers, "glances": glances}}


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


if __name__ == "__main__":
    sys.exit(main())
