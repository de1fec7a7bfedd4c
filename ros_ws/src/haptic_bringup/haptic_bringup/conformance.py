"""`driver_conformance`: check a driver against docs/driver_contract.md (pytest underneath).

    driver_conformance GRAPH [--allow-motion] [--emulate] [--domain-id N] [-- PYTEST_ARGS...]

GRAPH (an installed graph name or a YAML path) starts the driver alone: the MuJoCo sim
(`driver_sim`), the mock driver (`driver_mock`), the real drivers (`driver_robot`; with
--emulate against the wire-level emulators), or your hardware driver. The checks in
haptic_bringup/conformance_checks.py subscribe to its topics and, with --allow-motion only,
send it commands: rejected ones (NaN, wrong size, names, out of range, over-step, bad gains) that
must not move it, then one small, slow, in-range step it must follow, then silence it must hold
through. On a real robot the step is 0.02 rad on the wrist joint over 1 s; keep the e-stop at
hand. Exit 0 when every clause holds; otherwise pytest's report names each violated clause.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="driver_conformance",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("graph", help="graph that starts the driver (name or YAML path)")
    parser.add_argument("--allow-motion", action="store_true",
                        help="send commands (rejected ones, then a 0.02 rad step): opt-in")
    parser.add_argument("--emulate", action="store_true",
                        help="the graph's real device drivers against the wire-level emulators "
                             "(haptic_launch --emulate)")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS_DOMAIN_ID (default: a free one is leased)")
    parser.add_argument("--timeout", type=float, default=30.0,
                        help="s to wait for the driver's topics")
    args, rest = parser.parse_known_args(argv)
    import pytest

    from .graph_spec import GraphError, load_graph

    try:
        load_graph(args.graph)
    except GraphError as exc:
        print(f"driver_conformance: {exc}", file=sys.stderr)
        return 2
    os.environ["HAPTIC_CONFORMANCE_GRAPH"] = args.graph
    os.environ["HAPTIC_CONFORMANCE_MOTION"] = "1" if args.allow_motion else "0"
    os.environ["HAPTIC_CONFORMANCE_TIMEOUT"] = str(args.timeout)
    os.environ["HAPTIC_CONFORMANCE_EMULATE"] = "1" if args.emulate else "0"
    if args.domain_id is not None:
        os.environ["HAPTIC_CONFORMANCE_DOMAIN"] = str(args.domain_id)
    checks = Path(__file__).with_name("conformance_checks.py")
    extra = [a for a in rest if a != "--"]
    return int(pytest.main([str(checks), "-q", "-p", "no:cacheprovider", "-rs",
                            "--rootdir", str(checks.parent), *extra]))


if __name__ == "__main__":
    sys.exit(main())
