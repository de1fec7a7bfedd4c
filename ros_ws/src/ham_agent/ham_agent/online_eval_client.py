"""`online_eval_client`: runs presentations of the online evaluation through the graph.

For each presentation of its jobs file (JSON list, `ham_agent.online_eval.Presentation`) it
places the object with sim/place_object (offsets and yaw included) and asks ham_agent's
identify_object action for the answer. One `RESULT <json>` line per answer on stdout for the
`ham_online_eval` driver (haptic_bringup), which writes the results.

Exit codes: 0 done, 1 the graph failed (service or action missing, no answer), 2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

from haptic_common.cli import run_client
from haptic_common.spinning import ActionRejected, call, run_action
from haptic_msgs.action import IdentifyObject
from haptic_msgs.srv import PlaceObject
from rclpy.action import ActionClient
from rclpy.node import Node

from .online_eval import Answer, EvalError, Presentation


class GraphFailure(RuntimeError):
    """The graph did not answer: stop, keep what was answered."""


def load_jobs(path: Path) -> list[Presentation]:
    try:
        raw = json.loads(path.read_text())
        return [Presentation(**p) for p in raw]
    except (OSError, ValueError, TypeError) as exc:
        raise EvalError(f"{path}: not a jobs file ({exc})") from exc


def present(node: Node, place, ident: ActionClient, p: Presentation,
            timeout: float) -> Answer:
    try:
        res = call(node, place, PlaceObject.Request(object=p.obj, zone=p.zone, dx=p.dx,
                                                    dy=p.dy, dyaw=p.dyaw), timeout)
    except TimeoutError as exc:
        raise GraphFailure(str(exc)) from exc
    if not res.success:
        raise GraphFailure(f"placing {p.obj} in {p.zone} failed: {res.message}")
    t0 = time.monotonic()
    try:
        r, _ = run_action(ident, IdentifyObject.Goal(zone=p.zone, num_glances=p.glances,
                                                     confidence=p.confidence),
                          timeout, node=node)
    except (TimeoutError, ActionRejected) as exc:
        raise GraphFailure(str(exc)) from exc
    return Answer(p.index, r.label, max(r.probabilities, default=0.0), len(r.x),
                  [int(o) for o in r.outcomes], time.monotonic() - t0, bool(r.success),
                  r.message)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="online_eval_client",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--jobs", required=True, help="JSON list of presentations")
    parser.add_argument("--timeout", type=float, default=300.0,
                        help="s per service call or identification")
    parser.add_argument("--wait", type=float, default=60.0, help="s to wait for the graph")
    args, ros_args = parser.parse_known_args(argv)
    try:
        jobs = load_jobs(Path(args.jobs))
    except EvalError as exc:
        print(f"online_eval_client: error: {exc}", file=sys.stderr)
        return 2
    return run_client("online_eval_client", ros_args, lambda node: _serve(node, args, jobs),
                      failures=(GraphFailure,), ctrl_c_cancels=False)


def _serve(node: Node, args: argparse.Namespace, jobs) -> int:
    place = node.create_client(PlaceObject, "sim/place_object")
    ident = ActionClient(node, IdentifyObject, "identify_object")
    if not ident.wait_for_server(timeout_sec=args.wait):
        raise GraphFailure(f"action 'identify_object' not available after {args.wait:g} s")
    if not place.wait_for_service(timeout_sec=args.wait):
        raise GraphFailure(f"service 'sim/place_object' not available after {args.wait:g} s")
    time.sleep(0.3)  # a first request sent before the server matched its reply is lost
    for p in jobs:
        a = present(node, place, ident, p, args.timeout)
        print("RESULT " + json.dumps(asdict(a)), flush=True)
    return 0

if __name__ == "__main__":
    sys.exit(main())
