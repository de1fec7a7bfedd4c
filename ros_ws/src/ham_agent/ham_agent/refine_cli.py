"""`refine_cli`: ask a running ham_agent to refine one of its models on live glances
(the `refine_ham` action), with a progress bar from its feedback.

    refine_cli --zone zone_2 --glances 1 --budget 2000 --jitter 0.01,5 [--eval 10]
               [--validate 15] [--out DIR]

`haptic_launch refine` runs it in a graph with the simulator, both controllers and the agent.
The node scores the model on `--validate` fixed placements per object at the start, every
`--validate-every` updates and at the end, and serves the best-scoring snapshot (0: the last).
Prints the accuracy before and after (greedy identifications on fresh placements, `--eval` per
object), the snapshot chosen and the refined checkpoint, which the node serves from then on;
exits 1 if the goal fails or is refused (the node's message says why), 130 on Ctrl-C (the goal
is cancelled: the node keeps the checkpoint written so far).
"""

from __future__ import annotations

import argparse
import math
import sys

from haptic_common.cli import run_client
from haptic_common.spinning import ActionRejected, run_action
from haptic_msgs.action import RefineHam
from rclpy.action import ActionClient
from rclpy.node import Node


def parse_jitter(text: str) -> tuple[float, float]:
    """'DXY_M,DYAW_DEG' -> (m, rad)."""
    try:
        xy, yaw = (float(v) for v in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--jitter must be DXY_M,DYAW_DEG, got {text!r}") \
            from exc
    if not (math.isfinite(xy) and math.isfinite(yaw) and xy >= 0 and yaw >= 0):
        raise argparse.ArgumentTypeError(f"--jitter must be finite and >= 0, got {text!r}")
    return xy, math.radians(yaw)


def add_session_arguments(parser: argparse.ArgumentParser) -> None:
    """The refinement's own options (RefineSession's), shared with haptic_bringup's
    refine_cluster."""
    parser.add_argument("--zone", default="zone_2")
    parser.add_argument("--glances", type=int, default=1,
                        help="the model: ham_gNN (default 1: the one the other zone's jitter "
                             "costs most)")
    parser.add_argument("--budget", type=int, default=2000, help="live glances")
    parser.add_argument("--jitter", type=parse_jitter, default=(0.01, math.radians(5.0)),
                        metavar="DXY_M,DYAW_DEG", help="placement jitter (default 0.01,5)")
    parser.add_argument("--batch", type=int, default=0, help="episodes per update (0: 8)")
    parser.add_argument("--lr", type=float, default=0.0, help="Adam learning rate (0: 1e-3)")
    parser.add_argument("--eval", type=int, default=10,
                        help="greedy identifications per object before and after")
    parser.add_argument("--validate", type=int, default=15,
                        help="fixed validation placements per object; the best-scoring "
                             "snapshot is served (0: no validation, serve the last)")
    parser.add_argument("--validate-every", type=int, default=0,
                        help="updates between validations (0: 25)")
    parser.add_argument("--seed", type=int, default=0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="refine_cli", description=__doc__.split("\n")[0])
    add_session_arguments(parser)
    parser.add_argument("--out", default="", help="checkpoints (default: the node's train_dir)")
    parser.add_argument("--timeout", type=float, default=6 * 3600.0, help="s for the goal")
    args, ros_args = parser.parse_known_args(argv)
    for name in ("glances", "budget", "batch", "eval", "seed", "validate", "validate_every"):
        if getattr(args, name) < 0:
            parser.error(f"--{name.replace('_', '-')} must be >= 0")
    goal = RefineHam.Goal(zone=args.zone, glances=args.glances, budget=args.budget,
                          jitter_xy=args.jitter[0], jitter_yaw=args.jitter[1],
                          batch=args.batch, learning_rate=args.lr,
                          eval_presentations=args.eval, seed=args.seed,
                          output_dir=args.out, validation_presentations=args.validate,
                          validate_every=args.validate_every)
    from tqdm import tqdm

    bar = tqdm(total=args.budget, unit="glance", desc="refine_ham", dynamic_ncols=True)
    return run_client("refine_cli", ros_args, lambda node: _refine(node, args, goal, bar),
                      failures=(TimeoutError, ActionRejected),
                      interrupted="interrupted; the goal was cancelled", on_exit=bar.close)


def _refine(node: Node, args: argparse.Namespace, goal: RefineHam.Goal, bar) -> int:
    def on_feedback(fb) -> None:
        bar.n = int(fb.glances_used)
        post = {"phase": fb.phase, "episodes": fb.episodes, "updates": fb.updates}
        if fb.phase == "refine":
            post["reward"] = f"{fb.running_reward:.3f}"
        else:
            post["accuracy"] = f"{fb.accuracy:.3f}"
        bar.set_postfix(post, refresh=False)
        bar.refresh()

    client = ActionClient(node, RefineHam, "refine_ham")
    if not client.wait_for_server(timeout_sec=30.0):
        print("refine_cli: the refine_ham action is not available", file=sys.stderr)
        return 1
    res, _ = run_action(client, goal, args.timeout, feedback=on_feedback, node=node)
    bar.close()
    if not res.success:
        print(f"refine_cli: {res.message}", file=sys.stderr)
        return 1
    measured = (f"accuracy {res.accuracy_before:.3f} -> {res.accuracy_after:.3f} "
                f"({args.eval} greedy identifications per object)" if args.eval
                else "accuracy not measured (--eval 0)")
    print(f"refine_cli: {measured}, {res.glances_used} glances, "
          f"{res.episodes} episodes, {res.updates} updates, training accuracy "
          f"{res.train_accuracy:.3f}; checkpoint {res.checkpoint}", flush=True)
    if args.validate:
        print(f"refine_cli: served the snapshot after {res.served_updates} of "
              f"{res.updates} updates (validation {res.validation_accuracy:.3f} on "
              f"{args.validate} placements per object, {res.validation_glances} glances)",
              flush=True)
    return 0

if __name__ == "__main__":
    sys.exit(main())
