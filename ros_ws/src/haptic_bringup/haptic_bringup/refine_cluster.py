"""`refine_cluster`: online refinement with N robot stacks on a Ray cluster.

    refine_cluster --ray auto --workers 4 --zone zone_2 --glances 1 --budget 2000 \\
                   --jitter 0.01,5 [--eval 10] [--validate 15] [--out DIR]

The refinement `refine_ham` runs in the agent (ham_learning.refine.RefineSession: placements with
jitter, REINFORCE every `--batch` episodes, validation snapshots, the best one kept), with each
update's episodes and every evaluation's identifications spread over `--workers` robot stacks
(sim + controllers, Ray actors: haptic_bringup.cluster) instead of glanced one by one on the
agent's own. The learner is this process; each stack gets the current weights, places the
object, glances where the policy sends it and returns the images; the learner replays every
episode with gradients. The draws are made up front in a one-by-one run's order, so for the
same seed the algorithm gives the same result for any number of stacks (1 included) on the
same glances (tests/ham_learning/test_refine_session.py); the simulator itself repeats glances only
to within its run-to-run spread (docs/cluster.md).

Writes OUT/ham_gNN.pt (the served snapshot, with the agent's `refined` metadata); a ham_agent
started with `models_dir:=OUT` serves it. Exits 0 done, 1 the stacks failed, 2 bad arguments or
no cluster, 130 on Ctrl-C (the best snapshot so far is kept).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from ham_agent.refine_cli import add_session_arguments


class ClusterRunner:
    """ham_learning.refine.EpisodeRunner over robot-stack actors."""

    def __init__(self, stacks: list, zone: str, names: list[str], matmul: str) -> None:
        self.stacks, self.zone, self.names, self.matmul = stacks, zone, names, matmul
        self.version = 0

    def _weights(self, model) -> tuple[dict, Any]:
        import ray

        self.version += 1
        state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        return model.config.to_dict(), ray.put(state)

    def _run(self, items: list, call, done) -> list:
        from . import cluster

        out: list = [None] * len(items)

        def on_result(item, result) -> None:
            out[item[0]] = result
            done(item[0], result)

        code = cluster.run_items(self.stacks, list(enumerate(items)), call, on_result,
                                 len(items), "item", "refine_cluster", progress=False)
        if code == 130:
            raise KeyboardInterrupt
        if code:
            raise RuntimeError("every robot stack is lost")
        return out

    def episodes(self, model, jobs, done) -> list:
        cfg, ref = self._weights(model)
        v = self.version

        def call(actor, item):
            return actor.refine_episode.remote(cfg, ref, v, self.zone, self.names, item[1],
                                               self.matmul)

        return self._run(list(jobs), call, lambda i, _r: done(i))

    def answers(self, model, placements, glances: int, done) -> list[int]:
        cfg, ref = self._weights(model)
        v = self.version

        def call(actor, item):
            return actor.refine_answer.remote(cfg, ref, v, self.zone, self.names, item[1],
                                              glances, self.matmul)

        return self._run(list(placements), call, done)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="refine_cluster", description=__doc__.split("\n")[0])
    parser.add_argument("--ray", required=True, metavar="ADDRESS",
                        help="the Ray cluster (auto: the one on this machine)")
    parser.add_argument("--workers", type=int, default=0,
                        help="robot stacks on the cluster (0: as many as it has room for)")
    add_session_arguments(parser)
    parser.add_argument("--models", default="", help="checkpoints (default: the shipped ones)")
    parser.add_argument("--out", required=True, help="directory of the refined checkpoint")
    parser.add_argument("--graph", default="glance", help="each stack's graph")
    parser.add_argument("--timeout", type=float, default=90.0, help="s per glance")
    args = parser.parse_args(argv)
    for name in ("workers", "glances", "budget", "batch", "eval", "seed", "validate",
                 "validate_every"):
        if getattr(args, name) < 0:
            parser.error(f"--{name.replace('_', '-')} must be >= 0")
    from ham_learning.arithmetic import resolve_matmul
    from ham_learning.checkpoint import CheckpointError, load_checkpoint
    from ham_learning.paths import default_models_dir, model_name
    from ham_learning.refine import RefineConfig, RefinedCheckpoint, RefineSession
    from haptic_common.zones import ZoneConfig
    from tqdm import tqdm

    from . import cluster

    try:
        if args.zone not in ZoneConfig.load().zones:
            raise ValueError(f"unknown zone {args.zone!r}")
        src = Path(args.models) if args.models else default_models_dir()
        model, meta = load_checkpoint(src / model_name(args.glances, False))
        names = [str(o) for o in meta["objects"]]
        cfg = RefineConfig(batch=args.batch or RefineConfig.batch,
                           learning_rate=args.lr or RefineConfig.learning_rate)
        matmul = resolve_matmul("auto").dtype
        session = RefineSession(model, len(names), args.glances, args.budget, cfg,
                                args.jitter[0], args.jitter[1], args.seed, args.eval,
                                args.validate,
                                args.validate_every or RefineSession.validate_every, 10, matmul)
        cluster.connect(args.ray)
        n = args.workers or max(1, cluster.room())
        stacks = cluster.start_stacks(args.graph, n, str(Path(args.out).resolve() / "logs"),
                                      args.timeout, tool="refine_cluster")
    except (ValueError, CheckpointError, OSError, cluster.ClusterError) as exc:
        print(f"refine_cluster: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) / model_name(args.glances, False)
    per_eval = args.eval * len(names) * args.glances
    total = (args.budget // args.glances) * args.glances + 2 * per_eval
    kept = RefinedCheckpoint(out, meta, session, args.zone, stacks=n, ray=args.ray)
    bar = tqdm(total=total, unit="glance", desc="refine_cluster", dynamic_ncols=True)
    glances_done = [0]

    def feedback(phase: str, accuracy: float) -> None:
        if phase != "validate":
            glances_done[0] += args.glances
            bar.update(min(glances_done[0], total) - bar.n)
        post = {"phase": phase, "updates": session.refiner.updates}
        post["accuracy" if phase != "refine" else "reward"] = (
            f"{accuracy:.3f}" if phase != "refine" else f"{session.running:.3f}")
        bar.set_postfix(post, refresh=False)

    hosts = ", ".join(f"{s.k}: {s.info['host']} ({s.info['node_ip']})" for s in stacks)
    print(f"refine_cluster: {n} robot stack(s) on the Ray cluster at {args.ray}: {hosts}",
          flush=True)
    t0 = time.monotonic()
    try:
        with cluster.sigterm_as_interrupt():
            r = session.run(ClusterRunner(stacks, args.zone, names, matmul), kept.snapshot,
                            feedback)
    except KeyboardInterrupt:
        bar.close()
        print(f"refine_cluster: interrupted; {'kept ' + str(out) if out.is_file() else ''}",
              file=sys.stderr)
        return 130
    except RuntimeError as exc:
        bar.close()
        print(f"refine_cluster: {exc}", file=sys.stderr)
        return 1
    finally:
        cluster.stop_stacks(stacks)
    bar.close()
    kept.finish(model, r)
    measured = (f"accuracy {r.accuracy_before:.3f} -> {r.accuracy_after:.3f} ({args.eval} "
                "greedy identifications per object)" if args.eval else "accuracy not measured")
    print(f"refine_cluster: {measured}, {r.glances_used} glances, {r.episodes} episodes, "
          f"{r.updates} updates on {n} stack(s) in {time.monotonic() - t0:.0f} s, training "
          f"accuracy {r.train_accuracy:.3f}; checkpoint {out}", flush=True)
    if session.validation:
        print(f"refine_cluster: served the snapshot after {r.served_updates} of {r.updates} "
              f"updates (validation {r.validation_accuracy:.3f} on {args.validate} placements "
              f"per object, {r.validation_glances} glances)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
