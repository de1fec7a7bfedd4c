"""`ham_online_eval`: the paper's online evaluation (Fig. 4, right) through the whole graph.

    ham_online_eval --out out/online_eval                       # the paper's protocol
    ham_online_eval --out DIR --zone zone_2 --jitter 0.01,0.01,5 # other zone, placement jitter
    ham_online_eval --out DIR --quick                            # 1 and 2 glances, 1 trial

Each presentation places an object with sim/place_object and asks ham_agent's identify_object
for the answer: agent -> glance controller -> Cartesian controller -> MuJoCo sim, separate
processes over DDS, in leased domains (`--workers` robot stacks side by side). The graph each
worker runs is written to OUT/graph.yaml (and OUT/world.yaml with `--noise`). Results:
OUT/results.csv (one row per identification), table.md (beside the paper's figures),
accuracy.png, summary.json; answers are appended to OUT/answers.jsonl as they come, so a rerun
with the same options resumes. Protocol and tables: ham_agent.online_eval.

    ham_online_eval --out DIR --ray auto          # robot stacks over the Ray cluster here
    ham_online_eval --out DIR --ray HEAD:6379 --workers 8

With `--ray ADDRESS` (`auto`: the cluster `ray start` made on this machine) the same plan runs
on `--workers` robot stacks spread over the cluster's nodes (default: as many as its free CPUs
hold), each stack getting the presentations a local worker would (haptic_bringup.cluster):
the answers are a local run's, up to the rounding-sized spread of the probabilities between
any two runs; everything is written on this machine as above. Each stack runs
OUT/graph.yaml (and OUT/world.yaml, `--models`), so with nodes on other machines OUT and
`--models` must be on a filesystem every node sees at the same path: a stack that cannot read
its graph fails naming the file, and the run exits 2. A stack lost mid-run gives its
presentations to the others.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from dataclasses import asdict
from pathlib import Path

import yaml
from ham_agent.online_eval import (
    Answer,
    EvalError,
    Jitter,
    Presentation,
    csv_row,
    plan,
    table,
    write_outputs,
)
from ham_learning.checkpoint import CheckpointError

from .workers import StackWorker, run_stacks

QUICK = {"glances": [1, 2], "trials": 1, "presentations": 1}


def parse_glances(text: str) -> list[int]:
    """'1-10' or '1,2,8' -> glance counts."""
    try:
        if "-" in text:
            a, b = (int(v) for v in text.split("-"))
            out = list(range(a, b + 1))
        else:
            out = [int(v) for v in text.split(",")]
    except ValueError as exc:
        raise EvalError(f"--glances must be A-B or A,B,..., got {text!r}") from exc
    if not out or any(not 1 <= g <= 10 for g in out) or len(set(out)) != len(out):
        raise EvalError(f"glance counts must be distinct, in 1..10, got {out}")
    return out


def parse_noise(text: str) -> dict[str, float]:
    """'TACTILE_STD,DEAD_TAXELS,GAIN_STD' -> world.yaml's noise section."""
    parts = text.split(",")
    if len(parts) != 3:
        raise EvalError(f"--noise must be TACTILE_STD,DEAD_TAXELS,GAIN_STD, got {text!r}")
    try:
        std, dead, gain = float(parts[0]), int(parts[1]), float(parts[2])
    except ValueError as exc:
        raise EvalError(f"--noise must be a number, an integer and a number, got {text!r}") \
            from exc
    return {"tactile_std": std, "dead_taxels": dead, "gain_std": gain}


def model_objects(models: Path | None, glances: list[int]) -> tuple[str, ...]:
    """The classes the models answer with (each glance count's checkpoint must exist and
    agree): the objects presented."""
    from ham_learning.checkpoint import load_checkpoint
    from ham_learning.paths import default_models_dir, model_name

    names: tuple[str, ...] | None = None
    for g in glances:
        path = (models or default_models_dir()) / model_name(g, False)
        _, meta = load_checkpoint(path)
        mine = tuple(str(o) for o in meta.get("objects", ()))
        if names is not None and mine != names:
            raise EvalError(f"{path}: classes {mine} differ from the other models' {names}")
        names = mine
    if not names:
        raise EvalError("the models name no classes (meta 'objects')")
    return names


def write_graph(out: Path, args, world: Path | None) -> Path:
    """The graph every worker runs: the glance stack and ham_agent (lockstep sim)."""
    sim = {"lockstep": True, "lockstep_lag": 1, "seed": args.seed}
    if world is not None:
        sim["world_file"] = str(world)
    agent = {"policy": args.policy, "seed": args.seed}
    if args.models:
        agent["models_dir"] = str(Path(args.models).resolve())
    graph = {
        "description": "ham_online_eval: sim (lockstep) + controllers + HAM agent",
        "params": ["pkg://haptic_bringup/config/common.yaml"],
        "nodes": [
            {"name": "haptic_sim", "role": "driver", "package": "haptic_sim",
             "executable": "sim_node", "params": ["pkg://haptic_sim/config/sim.yaml"],
             "parameters": sim},
            {"name": "cartesian_impedance_controller", "package": "haptic_glance_controller",
             "executable": "cartesian_controller_node",
             "params": ["pkg://haptic_glance_controller/config/"
                        "cartesian_impedance_controller.yaml"]},
            {"name": "glance_controller", "package": "haptic_glance_controller",
             "executable": "glance_node",
             "params": ["pkg://haptic_glance_controller/config/glance_controller.yaml"]},
            {"name": "ham_agent", "package": "ham_agent", "executable": "ham_agent_node",
             "params": ["pkg://ham_agent/config/ham_agent.yaml"], "parameters": agent},
        ],
    }
    path = out / "graph.yaml"
    path.write_text(yaml.safe_dump(graph, sort_keys=False))
    return path


def write_world(out: Path, noise: dict[str, float]) -> Path:
    """The installed world with a sensor-noise section (haptic_sim.noise validates it)."""
    from .graph_spec import share_dir

    world = yaml.safe_load((share_dir("haptic_sim") / "config" / "world.yaml").read_text())
    world["noise"] = noise
    path = out / "world.yaml"
    path.write_text(yaml.safe_dump(world, sort_keys=False))
    return path


class Worker(StackWorker):
    """One eval graph + one online_eval_client (its presentations) in a leased domain; each
    answer goes to `on_answer` as it comes."""

    def __init__(self, k: int, jobs: list[Presentation], graph: Path, out: Path,
                 on_answer, timeout: float) -> None:
        from .processes import resolve_executable

        self._on_answer = on_answer
        jobs_file = out / "logs" / f"worker{k}_jobs.json"
        jobs_file.parent.mkdir(parents=True, exist_ok=True)
        jobs_file.write_text(json.dumps([asdict(p) for p in jobs]))
        super().__init__(k, str(graph), [str(resolve_executable("ham_agent",
                                                                "online_eval_client")),
                                         "--jobs", str(jobs_file), "--timeout", str(timeout)],
                         out / "logs")

    def on_line(self, line: str) -> bool:
        if line.startswith("RESULT "):
            self._on_answer(Answer(**json.loads(line[7:])))
            return True
        return False


def _options(args) -> dict:
    """What defines the run (a resumed run must match)."""
    keys = ("glances", "trials", "presentations", "zone", "jitter", "policy", "confidence",
            "noise", "seed", "models")
    return {k: getattr(args, k) for k in keys}


def _load_answers(out: Path, options: dict, presentations: list[Presentation]
                  ) -> dict[int, Answer]:
    """Answers already in OUT (same options), by presentation index."""
    opts, answers = out / "options.json", out / "answers.jsonl"
    if opts.is_file():
        have = json.loads(opts.read_text())
        if have != json.loads(json.dumps(options)):
            raise EvalError(f"{out} holds a run with other options ({have}); use another --out "
                            "or delete it")
    out.mkdir(parents=True, exist_ok=True)
    opts.write_text(json.dumps(options, indent=1))
    done: dict[int, Answer] = {}
    lines = answers.read_text().splitlines() if answers.is_file() else []
    for i, line in enumerate(lines):
        try:
            a = Answer(**json.loads(line))
        except (ValueError, TypeError):
            if i == len(lines) - 1:
                break  # the last line, cut by a kill
            raise EvalError(f"{answers}: line {i + 1} is not an answer") from None
        if 0 <= a.index < len(presentations):
            done[a.index] = a
    return done


def run(args) -> int:
    out = Path(args.out)
    if args.quick:
        args.glances, args.trials, args.presentations = (",".join(map(str, QUICK["glances"])),
                                                         QUICK["trials"], QUICK["presentations"])
    try:
        jitter = Jitter.parse(args.jitter) if args.jitter else Jitter()
        glances = parse_glances(args.glances)
        noise = parse_noise(args.noise) if args.noise else None
        if args.workers is not None and args.workers < 1:
            raise EvalError(f"--workers must be >= 1, got {args.workers}")
        if args.ray is not None and not args.ray.strip():
            raise EvalError("--ray needs an ADDRESS (HOST:PORT) or auto")
        if args.policy not in ("greedy", "sample"):
            raise EvalError(f"--policy must be greedy or sample, got {args.policy!r}")
        if args.models and not any(Path(args.models).glob("ham_g*.pt")):
            raise EvalError(f"--models {args.models}: no ham_gNN.pt checkpoints there")
        from haptic_common.zones import ZoneConfig

        zones = ZoneConfig.load().zones
        if args.zone not in zones:
            raise EvalError(f"unknown zone {args.zone!r} (zones: {', '.join(sorted(zones))})")
        objects = model_objects(Path(args.models) if args.models else None, glances)
        presentations = plan(objects, glances, args.trials, args.presentations, args.zone,
                             jitter, args.seed, args.confidence)
        if noise is not None:
            from haptic_sim.noise import SensorNoise  # validates; the sim reads the same

            SensorNoise.from_dict(noise)
        done = _load_answers(out, _options(args), presentations)
    except (EvalError, CheckpointError, ValueError, OSError) as exc:
        print(f"ham_online_eval: error: {exc}", file=sys.stderr)
        return 2
    todo = [p for p in presentations if p.index not in done]
    if args.ray is not None and todo:
        from .cluster import ClusterError, connect

        try:
            connect(args.ray)
        except ClusterError as exc:
            print(f"ham_online_eval: error: {exc}", file=sys.stderr)
            return 2
    world = write_world(out, noise) if noise is not None else None
    graph = write_graph(out, args, world)
    print(f"ham_online_eval: {len(presentations)} identifications (glances {glances}, "
          f"{args.trials} trials x {args.presentations} presentations x {len(objects)} objects) "
          f"in {args.zone}, jitter {jitter}, policy {args.policy}; {len(done)} already in {out}",
          flush=True)
    lock = threading.Lock()
    t0 = time.monotonic()
    where: dict[str, object] = {"workers": args.workers or 2}
    if args.ray is not None:
        where = {"ray": args.ray, "workers": args.workers}
    if todo:
        answers_file = open(out / "answers.jsonl", "a")  # noqa: SIM115

        def on_answer(a: Answer) -> None:
            with lock:
                done[a.index] = a
                answers_file.write(json.dumps(asdict(a)) + "\n")
                answers_file.flush()

        try:
            if args.ray is not None:
                code = _run_ray(todo, graph, out, on_answer, args, done, where)
            else:
                code = _run_workers(todo, graph, out, on_answer, args, lock, done)
        finally:
            answers_file.close()
        if code:
            return code
    wall = time.monotonic() - t0
    rows = [csv_row(p, done[p.index]) for p in presentations]
    title = (f"{args.zone}, jitter {jitter.dx * 100:g} cm / {jitter.dy * 100:g} cm / "
             f"{math.degrees(jitter.dyaw):g} deg, policy {args.policy}"
             + (f", noise {args.noise}" if args.noise else ""))
    summary = write_outputs(out, rows, {**_options(args), "wall_s_this_run": round(wall, 1),
                                        **where}, title)
    print(table(summary))
    print(f"ham_online_eval: wrote {out}/results.csv, table.md, accuracy.png, summary.json; "
          f"this run {len(todo)} identifications in {wall:.0f} s", flush=True)
    return 0


def _run_workers(todo, graph: Path, out: Path, on_answer, args, lock, done) -> int:
    n = min(args.workers or 2, len(todo))
    start = len(done)

    def answered() -> int:
        with lock:
            return len(done) - start

    code = run_stacks(lambda k: Worker(k, todo[k::n], graph, out, on_answer, args.timeout), n,
                      len(todo), answered, "ham_online_eval", "identification",
                      "the answers so far are kept")
    return _all_answered(code, todo, done)


def _all_answered(code: int, todo, done) -> int:
    """`code`, or 1 if the run ended well but a presentation got no answer."""
    missing = [p.index for p in todo if p.index not in done]
    if code == 0 and missing:
        print(f"ham_online_eval: {len(missing)} presentations got no answer (first "
              f"{missing[0]}); rerun to resume", file=sys.stderr)
        return 1
    return code


def _run_ray(todo, graph: Path, out: Path, on_answer, args, done, where: dict) -> int:
    """The presentations over robot stacks on the Ray cluster (connected); `where` gets the
    stacks' count and hosts. 2 if the stacks cannot start, else as _run_workers."""
    from . import cluster

    n = min(args.workers or max(1, cluster.room()), len(todo))
    where["workers"] = n

    stacks: list = []
    with cluster.sigterm_as_interrupt():
        try:
            try:
                stacks = cluster.start_stacks(str(graph), n, str(out / "logs"), args.timeout,
                                              tool="ham_online_eval")
            except cluster.ClusterError as exc:
                print(f"ham_online_eval: error: {exc}", file=sys.stderr)
                return 2
            where["hosts"] = [s.info.get("host", "?") for s in stacks]
            print(f"ham_online_eval: {n} robot stack(s) on the Ray cluster at {args.ray}: "
                  + ", ".join(f"{s.info.get('host', '?')} (domain "
                              f"{s.info.get('domain_id', '?')})" for s in stacks), flush=True)
            code = cluster.run_items(
                stacks, todo,
                call=lambda actor, p: actor.identify.remote(asdict(p), args.timeout),
                on_result=lambda p, a: on_answer(Answer(**a)),
                total=sum(p.glances for p in todo), unit="glance", tool="ham_online_eval",
                per_item=lambda p: p.glances)
        except KeyboardInterrupt:
            print("ham_online_eval: stopped; rerun the same command to resume",
                  file=sys.stderr)
            code = 130
        finally:
            cluster.stop_stacks(stacks)
    return _all_answered(code, todo, done)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ham_online_eval", description=__doc__.split("\n")[0])
    parser.add_argument("--out", required=True, help="results directory (resumable)")
    parser.add_argument("--glances", default="1-10", help="glance counts: A-B or A,B,...")
    parser.add_argument("--trials", type=int, default=4)
    parser.add_argument("--presentations", type=int, default=20,
                        help="per object and trial")
    parser.add_argument("--zone", default="zone_1")
    parser.add_argument("--jitter", default="", metavar="DX,DY,DYAW_DEG",
                        help="placement jitter: uniform +-DX, +-DY (m), +-DYAW (deg)")
    parser.add_argument("--policy", default="greedy", help="greedy | sample (the agent's)")
    parser.add_argument("--confidence", type=float, default=0.0,
                        help="stop when sure at this top probability (0: all glances)")
    parser.add_argument("--noise", default="", metavar="STD,DEAD,GAIN_STD",
                        help="tactile noise: per-taxel Gaussian std, dead taxels, gain spread")
    parser.add_argument("--models", default="", help="checkpoints (default: the shipped ones)")
    parser.add_argument("--seed", type=int, default=0, help="jitter, sampling and noise seed")
    parser.add_argument("--workers", type=int, default=None,
                        help="robot stacks side by side (default 2); with --ray, over the "
                             "cluster (default: as many as its free CPUs hold)")
    parser.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="run the robot stacks on the Ray cluster at ADDRESS (HOST:PORT, "
                             "or auto: the one on this machine)")
    parser.add_argument("--timeout", type=float, default=300.0,
                        help="s per identification before a worker gives up")
    parser.add_argument("--quick", action="store_true",
                        help="1 and 2 glances, 1 trial, 1 presentation per object")
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
