"""`identify_cli`: place objects in the simulator and let the agent identify each one.

    identify_cli --objects cuboid prism half_cylinder house --glances 4 [--zone zone_1]

Without the simulator's sim/place_object (a real robot), or with --operator, it asks the
operator to place each object (Enter at a terminal, else a call of the operator/confirm
service). Prints the agent's answer, its probability and the glances it
chose; exits 1 if a service is missing or an identification fails, 0 otherwise (wrong answers
are reported, not errors).
"""

from __future__ import annotations

import argparse
import math
import sys

from haptic_common.cli import run_client
from haptic_common.operator import Operator
from haptic_common.spinning import ActionRejected, call, run_action
from haptic_msgs.action import ExecuteGlance, IdentifyObject
from haptic_msgs.srv import PlaceObject
from rclpy.action import ActionClient
from rclpy.node import Node

OUTCOMES = {v: k for k, v in vars(ExecuteGlance.Result).items()
            if k.isupper() and isinstance(v, int)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="identify_cli", description=__doc__.split("\n")[0])
    parser.add_argument("--objects", nargs="+", default=["cuboid", "prism", "half_cylinder",
                                                         "house"])
    parser.add_argument("--zone", default="zone_1")
    parser.add_argument("--glances", type=int, default=0, help="0: the agent's default")
    parser.add_argument("--timeout", type=float, default=300.0, help="s per identification")
    parser.add_argument("--operator", action="store_true",
                        help="a person places each object (real robot); default: the "
                             "simulator's sim/place_object, or the operator if it is absent")
    args, ros_args = parser.parse_known_args(argv)
    return run_client("identify_cli", ros_args, lambda node: _identify(node, args),
                      failures=(TimeoutError, ActionRejected),
                      interrupted="interrupted; the running identification was cancelled")


def _identify(node: Node, args: argparse.Namespace) -> int:
    right = 0
    ident = ActionClient(node, IdentifyObject, "identify_object")
    place = node.create_client(PlaceObject, "sim/place_object")
    if not ident.wait_for_server(timeout_sec=30.0):
        print("identify_cli: the identify_object action is not available", file=sys.stderr)
        return 1
    operator = None
    if args.operator or not place.wait_for_service(timeout_sec=5.0):
        print("identify_cli: no sim/place_object: operator mode", flush=True)
        operator = Operator(node)
    for obj in args.objects:
        if operator is not None:
            operator.ask(f"place the {obj} in {args.zone}")
        else:
            res = call(node, place, PlaceObject.Request(object=obj, zone=args.zone), 30.0)
            if not res.success:
                print(f"identify_cli: placing {obj}: {res.message}", file=sys.stderr)
                return 1
        res, _ = run_action(ident, IdentifyObject.Goal(zone=args.zone,
                                                       num_glances=args.glances),
                            args.timeout, node=node)
        if not res.success:
            print(f"identify_cli: {obj}: {res.message}", file=sys.stderr)
            return 1
        right += res.label == obj
        p = max(res.probabilities)
        poses = ", ".join(f"({x:+.2f}, {phi / math.pi:+.2f}pi {OUTCOMES[o][0]})"
                          for x, phi, o in zip(res.x, res.phi, res.outcomes, strict=True))
        print(f"{obj:>13}: identified as {res.label:<13} p={p:.2f} "
              f"{'RIGHT' if res.label == obj else 'WRONG'}  {res.wall_time:.1f} s  "
              f"glances (x, phi, outcome): {poses}", flush=True)
    print(f"identify_cli: {right}/{len(args.objects)} right", flush=True)
    return 0

if __name__ == "__main__":
    sys.exit(main())
