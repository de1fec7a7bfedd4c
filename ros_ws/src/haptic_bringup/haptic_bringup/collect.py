"""`collect_dataset`: record the cached 41 x 41 x 4 haptic-glance dataset through the graph.

    collect_dataset --out data/haptic_glances.h5 [--workers 2]
    collect_dataset --out data/haptic_glances.h5 --shard I/N [--workers 2]   # machine I of N
    collect_dataset --merge DIR [DIR ...] --out data/haptic_glances.h5
    collect_dataset --out data/haptic_glances.h5 --ray auto [--workers N]  # over a Ray cluster

Starts `--workers` copies of the robot stack (graph `glance`: sim + Cartesian controller +
glance controller), each in its own leased ROS_DOMAIN_ID with a `dataset_collector` node,
shares the grid's rows among them, shows one progress bar (rate, ETA), and assembles the
part files into one HDF5 file with its metadata. Interrupted (Ctrl-C, SIGKILL, a crash), the
same command continues from the rows already on disk (`<out>.parts/`). Logs of every process
are in `<out>.parts/logs/`.

On K machines: machine I of N (`--shard I/N`, 1 <= I <= N) records only rows I-1, I-1+N,
I-1+2N, ... of the grid (`shard_rows`) into `<out>.shardIofN.parts/`, resumable the same way,
and writes no HDF5. `--merge` takes the parts directories of all machines, checks that every
row of the grid is there exactly once (or as identical copies) and that every directory was
recorded for the same grid with the same code, configuration and versions (`provenance()`,
kept in each directory's manifest.json), and assembles the same validated HDF5 a
single-machine run writes. How-to: docs/dataset.md.

On a Ray cluster (`--ray ADDRESS`, `auto` for the one on this machine; docs/cluster.md):
`--workers` robot stacks (default: as many as the cluster has room for), one Ray actor each
(haptic_bringup.cluster), record the rows, dealt to them as local workers get them; each row
comes back to this machine, which writes its part file, so the parts directory, the resume and
the assembled file are a local run's. A stack lost with its node gives its rows to the others.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import re
import socket
import sys
import time
from pathlib import Path

from haptic_dataset.dataset import (
    DatasetError,
    DatasetSpec,
    assemble,
    load_dataset,
    merge_parts,
    part_path,
)

from .provenance import provenance, provenance_diff
from .workers import StackWorker, run_stacks


class Worker(StackWorker):
    """One robot stack + one dataset_collector (its rows) in a leased domain."""

    def __init__(self, k: int, rows: list[tuple[int, int]], args, parts: Path) -> None:
        from .processes import resolve_executable

        self.rows, self.done = rows, 0
        cmd = [str(resolve_executable("ham_agent", "dataset_collector")), "--parts", str(parts),
               "--rows", ",".join(f"{o}:{i}" for o, i in rows), "--timeout", str(args.timeout)]
        if args.config:
            cmd += ["--config", str(args.config)]
        super().__init__(k, args.graph, cmd, parts / "logs")

    def on_line(self, line: str) -> bool:
        if line.startswith("PROGRESS "):
            self.done = int(line.split()[1])
            return True
        return False


def parse_shard(text: str) -> tuple[int, int]:
    """'2/3' -> (2, 3): machine 2 of 3. Strict: two decimal integers, 1 <= I <= N."""
    m = re.fullmatch(r"([0-9]+)/([0-9]+)", text)
    if not m:
        raise DatasetError(f"--shard must be I/N (machine I of N, e.g. 1/3), got {text!r}")
    i, n = int(m[1]), int(m[2])
    if n < 1 or not 1 <= i <= n:
        raise DatasetError(f"--shard {text}: need 1 <= I <= N (machines are numbered 1..N)")
    return i, n


def shard_rows(rows: list[tuple[int, int]], i: int, n: int) -> list[tuple[int, int]]:
    """Machine i of n records every n-th row from row i - 1: each row in exactly one shard,
    the shards' sizes within one row of each other and each shard spread over all objects
    (whose glances differ in cost)."""
    return rows[i - 1::n]


def default_parts(out: Path, shard: tuple[int, int] | None) -> Path:
    suffix = f".shard{shard[0]}of{shard[1]}.parts" if shard else ".parts"
    return out.with_name(out.name + suffix)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="collect_dataset", description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="data/haptic_glances.h5", help="HDF5 file to write")
    parser.add_argument("--parts", default=None,
                        help="part files (default: OUT.parts, with --shard OUT.shardIofN.parts)")
    parser.add_argument("--config", default=None, help="dataset YAML (default: installed)")
    parser.add_argument("--workers", type=int, default=None,
                        help="parallel robot stacks on this machine (default 2)")
    parser.add_argument("--shard", default=None, metavar="I/N",
                        help="record only machine I's share of the grid's rows, of N machines")
    parser.add_argument("--merge", nargs="+", default=None, metavar="DIR",
                        help="assemble OUT from the parts directories of several machines")
    parser.add_argument("--graph", default="glance", help="robot-stack graph to start")
    parser.add_argument("--timeout", type=float, default=90.0, help="s per service call")
    parser.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="record over the Ray cluster at ADDRESS (auto: this machine's); "
                             "--workers is then the number of robot stacks on it")
    args = parser.parse_args(argv)
    if args.merge is not None:
        return _merge(args)
    out = Path(args.out)
    workers = (2 if args.ray is None else 0) if args.workers is None else args.workers
    try:
        spec = DatasetSpec.load(args.config)
        if workers < 1 and not (args.ray and args.workers is None):
            raise DatasetError("--workers must be >= 1")
        shard = parse_shard(args.shard) if args.shard is not None else None
        rows = spec.rows()
        if shard and shard[1] > len(rows):
            raise DatasetError(f"--shard {args.shard}: the grid has {len(rows)} rows, so at "
                               f"most {len(rows)} machines")
        if shard:
            rows = shard_rows(rows, *shard)
        parts = Path(args.parts) if args.parts else default_parts(out, shard)
        manifest = _check_manifest(parts, spec, shard, provenance())
    except (DatasetError, OSError) as exc:
        print(f"collect_dataset: error: {exc}", file=sys.stderr)
        return 2
    todo = [r for r in rows if not part_path(parts, *r).is_file()]
    n_phi = len(spec.phi)
    share = f"shard {shard[0]}/{shard[1]}: {len(rows) * n_phi} of " if shard else ""
    print(f"collect_dataset: {share}{spec.size} glances ({' x '.join(map(str, spec.shape))}) in "
          f"{spec.zone}; {len(rows) - len(todo)}/{len(rows)} rows on disk "
          f"in {parts}", flush=True)
    t0 = time.monotonic()
    if todo:
        run = _run_ray if args.ray else _run_workers
        code = run(todo, n_phi, args, workers, parts)
        if code:
            return code
    wall = time.monotonic() - t0
    rate = len(todo) * n_phi / wall if todo and wall > 0 else 0.0
    last_run = {"wall_s": round(wall, 1), "workers": workers, "glances": len(todo) * n_phi,
                **({"ray": args.ray} if args.ray else {})}
    manifest = _update_manifest(parts, last_run=last_run, host=socket.gethostname(),
                                finished=_now())
    if shard:
        print(f"collect_dataset: shard {shard[0]}/{shard[1]} complete, {len(rows)} rows in "
              f"{parts}; this run {len(todo) * n_phi} glances in {wall:.0f} s "
              f"({rate:.2f} glances/s). Copy it to one machine with the other shards' and run "
              f"collect_dataset --merge DIR1 ... DIR{shard[1]} --out {out}", flush=True)
        return 0
    try:
        ds = _write(parts, spec, out, _metadata(manifest, _sim_info(parts), last_run))
    except DatasetError as exc:
        print(f"collect_dataset: error: {exc}", file=sys.stderr)
        return 1
    print(f"collect_dataset: wrote {out} ({out.stat().st_size / 1e6:.2f} MB, {ds.size} entries)"
          f"; this run {len(todo) * n_phi} glances in {wall:.0f} s ({rate:.2f} glances/s); "
          f"outcomes {ds.outcome_counts()}", flush=True)
    return 0


def _check_manifest(parts: Path, spec: DatasetSpec, shard: tuple[int, int] | None,
                    prov: dict) -> dict:
    """A parts directory belongs to one spec, one shard and one provenance: resuming with
    another grid, another share of it, or other code/config/versions would mix data."""
    path = parts / "manifest.json"
    want_shard = f"{shard[0]}/{shard[1]}" if shard else None
    if path.is_file():
        manifest = json.loads(path.read_text())
        have = manifest.get("fingerprint")
        if have != spec.fingerprint():
            raise DatasetError(f"{parts} holds rows of another grid/object set "
                               f"({have} != {spec.fingerprint()}): use another --out or "
                               "delete it")
        if manifest.get("shard") != want_shard:
            raise DatasetError(f"{parts} was started for {_share(manifest.get('shard'))}, not "
                               f"{_share(want_shard)}: use another --parts/--out or delete it")
        if "provenance" not in manifest:  # made before provenance was kept: adopt this one
            return _update_manifest(parts, provenance=prov)
        diff = provenance_diff(manifest["provenance"], prov)
        if diff:
            raise DatasetError(f"{parts} was recorded with other code/config/versions than "
                               f"this checkout has ({'; '.join(diff)}): resume with the same "
                               "checkout, or use another --out / --parts")
        return manifest
    parts.mkdir(parents=True, exist_ok=True)
    manifest = {"fingerprint": spec.fingerprint(), "spec": spec.__dict__, "shard": want_shard,
                "provenance": prov, "started": _now(), "host": socket.gethostname()}
    _write_json(path, manifest)
    return json.loads(path.read_text())


def _share(shard: str | None) -> str:
    return f"shard {shard}" if shard else "the whole grid"


def _update_manifest(parts: Path, **fields) -> dict:
    path = parts / "manifest.json"
    manifest = {**json.loads(path.read_text()), **fields}
    _write_json(path, manifest)
    return manifest


def _write_json(path: Path, obj: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj, indent=1, default=list))
    os.replace(tmp, path)


def _sim_info(parts: Path) -> dict:
    path = parts / "sim_info.json"
    return json.loads(path.read_text()) if path.is_file() else {}


def _merge(args) -> int:
    """`--merge DIR ...`: one validated HDF5 from the parts directories of K machines."""
    t0 = time.monotonic()
    bad = [f"--{k}" for k in ("shard", "parts", "workers") if getattr(args, k) is not None]
    if bad:
        print(f"collect_dataset: error: --merge takes no {', '.join(bad)}", file=sys.stderr)
        return 2
    out, dirs = Path(args.out), [Path(d) for d in args.merge]
    try:
        spec = DatasetSpec.load(args.config)
        seen = {}
        for d in dirs:
            if d.resolve() in seen:
                raise DatasetError(f"{d} is given twice (as {seen[d.resolve()]})")
            seen[d.resolve()] = d
        manifests = []
        for d in dirs:
            path = d / "manifest.json"
            if not path.is_file():
                raise DatasetError(f"{d}: not a collect_dataset parts directory (no "
                                   "manifest.json)")
            manifests.append(json.loads(path.read_text()))
    except (DatasetError, OSError, ValueError) as exc:
        print(f"collect_dataset: error: {exc}", file=sys.stderr)
        return 2
    try:
        prov, sim = _check_merge(dirs, manifests, spec)
        files = merge_parts(dirs, spec)
        _check_complete(files, spec, dirs, manifests)
        wall = time.monotonic() - t0
        meta = _metadata({"provenance": prov,
                          "started": min((m["started"] for m in manifests if m.get("started")),
                                         default=None)},
                         sim, {"wall_s": round(wall, 1), "workers": 0, "glances": 0})
        meta["merged_from"] = [
            {"parts": d.name, "shard": m.get("shard"), "host": m.get("host"),
             "rows": sum(1 for f in files.values() if f.parent == d),
             "started": m.get("started"), "last_run": m.get("last_run")}
            for d, m in zip(dirs, manifests, strict=True)]
        ds = _write(files, spec, out, meta)
    except DatasetError as exc:
        print(f"collect_dataset: error: {exc}", file=sys.stderr)
        return 1
    print(f"collect_dataset: merged {len(dirs)} parts directories ({len(files)} rows) into "
          f"{out} ({out.stat().st_size / 1e6:.2f} MB, {ds.size} entries); outcomes "
          f"{ds.outcome_counts()}", flush=True)
    return 0


def _check_merge(dirs: list[Path], manifests: list[dict], spec: DatasetSpec
                 ) -> tuple[dict, dict]:
    """Every directory recorded for `spec`'s grid with one provenance and one simulator
    setup; returns those two."""
    for d, m in zip(dirs, manifests, strict=True):
        if m.get("fingerprint") != spec.fingerprint():
            raise DatasetError(f"{d} holds rows of another grid/object set than the merge's "
                               f"({m.get('fingerprint')} != {spec.fingerprint()}): pass the "
                               "--config it was recorded with")
        if "provenance" not in m:
            raise DatasetError(f"{d}/manifest.json records no provenance (made by an older "
                               "collect_dataset): cannot check it matches the other parts")
    ref, ref_dir = manifests[0]["provenance"], dirs[0]
    for d, m in zip(dirs[1:], manifests[1:], strict=True):
        diff = provenance_diff(ref, m["provenance"])
        if diff:
            raise DatasetError(f"{d} was recorded with other code/config/versions than "
                               f"{ref_dir} ({'; '.join(diff)}; see manifest.json): record "
                               "every shard from the same commit and environment")
    # the simulator's description is a path on its machine; its content is in source_sha256
    sims = [(d, s, {**s, "description": Path(s.get("description", "")).name})
            for d, s in ((d, _sim_info(d)) for d in dirs) if s]
    for d, _, s in sims[1:]:
        diff = provenance_diff(sims[0][2], s)
        if diff:
            raise DatasetError(f"{d}/sim_info.json differs from {sims[0][0]}/sim_info.json "
                               f"({'; '.join(diff)}): the machines ran different setups")
    return ref, (sims[0][1] if sims else {})


def _check_complete(files: dict, spec: DatasetSpec, dirs: list[Path], manifests: list[dict]
                    ) -> None:
    missing = [r for r in spec.rows() if r not in files]
    if not missing:
        return
    o, ix = missing[0]
    where = ""
    shards = {m.get("shard"): d for d, m in zip(dirs, manifests, strict=True) if m.get("shard")}
    if shards:  # name the shard that should have recorded it (of the first N given)
        n = int(next(iter(shards)).split("/")[1])
        i = spec.rows().index(missing[0]) % n + 1
        d = shards.get(f"{i}/{n}")
        where = f"; it belongs to shard {i}/{n}, " + (
            f"whose parts directory {d} is not finished: rerun collect_dataset --shard {i}/{n}"
            if d else "whose parts directory was not given")
    raise DatasetError(f"{len(missing)} of {len(spec.rows())} rows are in none of the parts "
                       f"directories (first: object {o} '{spec.objects[o]}', x index {ix} = "
                       f"{spec.x[ix]:+.3f}){where}")


def _run_workers(todo, n_phi: int, args, workers: int, parts: Path) -> int:
    n = min(workers, len(todo))
    stacks: list[Worker] = []

    def make(k: int) -> Worker:
        stacks.append(Worker(k, todo[k::n], args, parts))
        return stacks[-1]

    return run_stacks(make, n, len(todo) * n_phi, lambda: sum(w.done for w in stacks),
                      "collect_dataset", "glance", "rows on disk are kept")


def _run_ray(todo, n_phi: int, args, workers: int, parts: Path) -> int:
    """The rows over robot stacks on a Ray cluster; each part file written here."""
    from . import cluster

    spec = DatasetSpec.load(args.config)
    try:
        cluster.connect(args.ray)
        n = min(workers or max(1, cluster.room()), len(todo))
        stacks = cluster.start_stacks(args.graph, n, str((parts / "logs").resolve()),
                                      args.timeout, tool="collect_dataset")
    except cluster.ClusterError as exc:
        print(f"collect_dataset: error: {exc}", file=sys.stderr)
        return 2
    with cluster.sigterm_as_interrupt():
        return _record_on(stacks, todo, n_phi, spec, args, parts)


def _record_on(stacks, todo, n_phi: int, spec: DatasetSpec, args, parts: Path) -> int:
    """collect_dataset --ray's rows on `stacks` (started): checked, recorded, stopped."""
    import ray
    from haptic_dataset.dataset import save_row

    from . import cluster

    n = len(stacks)
    try:
        mine = provenance()
        for s, theirs in zip(stacks, ray.get([s.actor.provenance.remote() for s in stacks]),
                             strict=True):
            diff = provenance_diff(mine, theirs)
            if diff:
                print(f"collect_dataset: error: robot stack {s.k} on {s.info['host']} "
                      f"({s.info['node_ip']}) records with other code/config/versions than "
                      f"this machine ({'; '.join(diff)}): check out and build the same commit "
                      "on every node", file=sys.stderr)
                return 2
        hosts = ", ".join(f"{s.k}: {s.info['host']} ({s.info['node_ip']}, domain "
                          f"{s.info['domain_id']})" for s in stacks)
        print(f"collect_dataset: {n} robot stack(s) on the Ray cluster at {args.ray}: {hosts}",
              flush=True)
        info = parts / "sim_info.json"
        if not info.exists():
            _write_json(info, ray.get(stacks[0].actor.sim_info.remote()))

        def on_row(row_key, row) -> None:
            if not part_path(parts, *row_key).is_file():  # a row is written once
                save_row(parts, spec, row)

        return cluster.run_items(
            stacks, todo, lambda actor, r: actor.record_row.remote(spec.__dict__, *r), on_row,
            len(todo) * n_phi, "glance", "collect_dataset", per_item=lambda _r: n_phi)
    finally:
        cluster.stop_stacks(stacks)


def _write(parts, spec: DatasetSpec, out: Path, meta: dict):
    """Assemble `parts` (a parts dir, or row -> part file) into `out` and load it back
    validated; DatasetError names what is wrong."""
    assemble(parts, spec, out, meta)
    return load_dataset(out, expect=spec)


def _metadata(manifest: dict, simulator: dict, last_run: dict) -> dict:
    return {**manifest["provenance"], "created": _now(), "started": manifest.get("started"),
            "simulator": simulator,
            "recorded_through": "execute_glance service of the ROS 2 graph "
                                "(glance controller -> Cartesian controller -> haptic_sim)",
            "failed_glances": "stored with their outcome and an all-zero pressure image",
            "last_run": last_run}


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


if __name__ == "__main__":
    sys.exit(main())
