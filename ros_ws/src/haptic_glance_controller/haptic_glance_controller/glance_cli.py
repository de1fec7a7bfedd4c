"""`glance_cli`: run haptic glances from the command line (there is no `ros2 action send_goal`).

    glance_cli --object cuboid --zone zone_1 --x 0.0 0.5 --phi 0.0 0.628
places the object through the simulator's sim/place_object (if that service exists), runs one
glance per (x, phi) pair as an execute_glance goal and prints each outcome; exits 1 on a failure
to reach the services, 130 on Ctrl-C (which cancels the running glance: the arm goes back up),
0 otherwise.
"""

from __future__ import annotations

import argparse
import sys

from haptic_common.cli import run_client
from haptic_common.glance_client import GlanceClient, GlanceError
from haptic_common.messages import msg_to_image
from haptic_common.spinning import call
from haptic_msgs.action import ExecuteGlance
from haptic_msgs.srv import PlaceObject
from rclpy.node import Node

OUTCOMES = {v: k for k, v in vars(ExecuteGlance.Result).items()
            if k.isupper() and isinstance(v, int)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="glance_cli", description=__doc__.split("\n")[0])
    parser.add_argument("--zone", default="zone_1")
    parser.add_argument("--object", default=None, help="place this object first (simulation)")
    parser.add_argument("--x", type=float, nargs="+", default=[0.0])
    parser.add_argument("--phi", type=float, nargs="+", default=[0.0])
    parser.add_argument("--timeout", type=float, default=60.0, help="s per call")
    args, ros_args = parser.parse_known_args(argv)
    if len(args.x) != len(args.phi):
        parser.error("--x and --phi need the same number of values")
    return run_client("glance_cli", ros_args, lambda node: _glances(node, args),
                      failures=(TimeoutError, GlanceError),
                      interrupted="interrupted; the running glance was cancelled")


def _glances(node: Node, args: argparse.Namespace) -> int:
    glance = GlanceClient(node, spin=node)
    if not glance.wait_for_server(args.timeout):
        print("glance_cli: the execute_glance action is not available", file=sys.stderr)
        return 1
    if args.object:
        place = node.create_client(PlaceObject, "sim/place_object")
        if not place.wait_for_service(timeout_sec=10.0):
            print("glance_cli: sim/place_object not available", file=sys.stderr)
            return 1
        res = call(node, place, PlaceObject.Request(object=args.object, zone=args.zone),
                   args.timeout)
        print(f"place {args.object} in {args.zone}: {res.message}", flush=True)
        if not res.success:
            return 1
    for x, phi in zip(args.x, args.phi, strict=True):
        res = glance.glance(args.zone, x, phi, args.timeout, busy_for=0.0)  # BUSY: said
        line = (f"glance x={x:+.2f} phi={phi:+.3f}: {OUTCOMES.get(res.outcome, res.outcome)}"
                f" peak {res.peak_force:.1f} N, {res.wall_time:.2f} s wall")
        if res.outcome == ExecuteGlance.Result.SUCCESS:
            img = msg_to_image(res.pressure)
            line += f", {int((img > 0.05).sum())} taxels, max {img.max():.2f}"
        else:
            line += f" ({res.message})"
        print(line, flush=True)
    return 0

if __name__ == "__main__":
    sys.exit(main())
