"""`dataset_collector`: records rows of the cached dataset through the graph.

For each (object, x) row it is given it places the object with sim/place_object (simulation;
on a real robot, or with --operator, it asks the operator: haptic_common.operator) and runs one
glance per phi of the grid through the execute_glance action, in the paper's order, then
writes the row as one part file (atomic). Rows whose part file exists are skipped, so a rerun
continues where a killed run stopped. The driver that recorded it (driver/info) goes into the
metadata.

Progress goes to stdout as `PROGRESS <glances done>` lines for the `collect_dataset` driver.
Exit codes: 0 done, 1 the graph failed (service missing, ERROR outcomes), 2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from haptic_common.cli import run_client
from haptic_common.glance_client import GlanceClient, GlanceError
from haptic_common.messages import msg_to_image, to_seconds
from haptic_common.operator import Operator
from haptic_common.spinning import call
from haptic_dataset.dataset import DatasetError, DatasetSpec, Row, part_path, save_row
from haptic_msgs.action import ExecuteGlance
from haptic_msgs.srv import GetDriverInfo, GetSimInfo, PlaceObject
from rclpy.node import Node

R = ExecuteGlance.Result
RETRIES = 2  # per glance, for outcomes that say nothing about the object (ERROR, BUSY)
BUSY_WAIT_S = 15.0  # s: a BUSY glance controller may still run a glance (longest ~8 s)


class GraphFailure(RuntimeError):
    """The robot stack did not answer or kept failing: stop, keep what was recorded."""


class Collector:
    """Service clients and the row loop; `call` spins this node until a future completes."""

    def __init__(self, node: Node, timeout: float, operator: bool = False) -> None:
        self.node, self.timeout = node, timeout
        self.operator: Operator | None = Operator(node) if operator else None
        self.glance = GlanceClient(node, spin=node)
        self.place = node.create_client(PlaceObject, "sim/place_object")
        self.info = node.create_client(GetSimInfo, "sim/info")
        self.driver_info = node.create_client(GetDriverInfo, "driver/info")
        self.placed: tuple[str, str] | None = None

    def wait(self, wait_s: float) -> None:
        if not self.glance.wait_for_server(wait_s):
            raise GraphFailure(f"action 'execute_glance' not available after {wait_s:g} s")
        if self.operator is None and not self.place.wait_for_service(
                timeout_sec=min(wait_s, 10.0)):
            self.node.get_logger().warning("no sim/place_object: operator mode (a person "
                                           "places each object)")
            self.operator = Operator(self.node)

    def call(self, client, request, timeout: float | None = None):
        try:
            return call(self.node, client, request, timeout or self.timeout)
        except TimeoutError as exc:
            raise GraphFailure(str(exc)) from exc

    def sim_info(self) -> dict:
        """What recorded the data: the driver (driver/info) and, in simulation, sim/info."""
        out: dict = {"operator_placed": self.operator is not None}
        if self.driver_info.wait_for_service(timeout_sec=5.0):
            d = self.call(self.driver_info, GetDriverInfo.Request())
            out.update(driver=d.driver, driver_mode=d.mode, state_rate=d.state_rate)
        if self.operator is None and self.info.wait_for_service(timeout_sec=5.0):
            res = self.call(self.info, GetSimInfo.Request())
            out.update(description=res.description, timestep=res.timestep,
                       lockstep=bool(res.lockstep), real_time_factor=res.real_time_factor)
        return out

    def place_object(self, obj: str, zone: str) -> None:
        if self.placed == (obj, zone):
            return
        if self.operator is not None:
            try:
                self.operator.ask(f"place the {obj} in {zone}")
            except TimeoutError as exc:
                raise GraphFailure(str(exc)) from exc
        else:
            res = self.call(self.place, PlaceObject.Request(object=obj, zone=zone))
            if not res.success:
                raise GraphFailure(f"placing {obj} in {zone} failed: {res.message}")
        self.placed = (obj, zone)

    def glance_once(self, zone: str, x: float, phi: float) -> ExecuteGlance.Result:
        """A grid glance's result: ERROR tried again RETRIES times, BUSY (an earlier glance
        still runs) waited out for up to BUSY_WAIT_S, uncounted; INVALID is a DatasetError."""
        last = None
        for _ in range(RETRIES + 1):
            try:
                res = self.glance.glance(zone, x, phi, self.timeout, busy_for=BUSY_WAIT_S)
            except GlanceError as exc:
                raise GraphFailure(str(exc)) from exc
            if res.outcome == R.INVALID:
                raise DatasetError(f"the glance controller refuses grid pose x={x} phi={phi}: "
                                   f"{res.message}")
            if res.outcome not in (R.ERROR, R.BUSY):
                return res
            last = res
            time.sleep(0.5)
        raise GraphFailure(f"glance x={x:+.3f} phi={phi:+.3f} failed {RETRIES + 1} times: "
                           f"{last.message}")

    def record_row(self, spec: DatasetSpec, obj: int, ix: int, on_glance) -> Row:
        t0 = time.monotonic()
        self.place_object(spec.objects[obj], spec.zone)
        row = Row.empty(obj, ix, len(spec.phi))
        for ip, phi in enumerate(spec.phi):
            res = self.glance_once(spec.zone, spec.x[ix], phi)
            row.outcome[ip] = res.outcome
            row.messages[ip] = res.message
            if res.outcome == R.SUCCESS:
                row.pressure[ip] = np.clip(msg_to_image(res.pressure), 0.0, 1.0)
            f, t = res.wrench.wrench.force, res.wrench.wrench.torque
            row.wrench[ip] = [f.x, f.y, f.z, t.x, t.y, t.z]
            p, q = res.sensor_pose.pose.position, res.sensor_pose.pose.orientation
            row.sensor_pose[ip] = [p.x, p.y, p.z, q.w, q.x, q.y, q.z]
            row.peak_force[ip] = res.peak_force
            row.sim_time[ip] = to_seconds(res.sensor_pose.header.stamp)
            on_glance()
        row.wall_time = time.monotonic() - t0
        return row


def parse_rows(text: str) -> list[tuple[int, int]]:
    """'0:3,1:0' -> [(0, 3), (1, 0)] (object index : x index)."""
    rows = []
    for item in filter(None, text.split(",")):
        o, _, i = item.partition(":")
        rows.append((int(o), int(i)))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="dataset_collector", description=__doc__.split("\n")[0])
    parser.add_argument("--parts", required=True, help="directory of part files")
    parser.add_argument("--config", default=None, help="dataset YAML (default: installed)")
    parser.add_argument("--rows", default=None,
                        help="rows to record as OBJ:IX,...; default: all of the grid")
    parser.add_argument("--timeout", type=float, default=90.0, help="s per service call")
    parser.add_argument("--wait", type=float, default=60.0, help="s to wait for the services")
    parser.add_argument("--operator", action="store_true",
                        help="a person places each object (real robot: no sim/place_object); "
                             "confirm with Enter or the operator/confirm service")
    args, ros_args = parser.parse_known_args(argv)
    try:
        spec = DatasetSpec.load(args.config)
        rows = parse_rows(args.rows) if args.rows else spec.rows()
        bad = [r for r in rows if r not in set(spec.rows())]
        if bad:
            raise DatasetError(f"rows {bad} are not on the grid {spec.shape}")
    except (DatasetError, ValueError, OSError) as exc:
        print(f"dataset_collector: error: {exc}", file=sys.stderr)
        return 2
    return run_client("dataset_collector", ros_args,
                      lambda node: _collect(node, args, spec, rows, Path(args.parts)),
                      failures=(GraphFailure,), errors=(DatasetError,), ctrl_c_cancels=False)


def _collect(node: Node, args: argparse.Namespace, spec: DatasetSpec, rows, parts: Path) -> int:
    col = Collector(node, args.timeout, operator=args.operator)
    col.wait(args.wait)
    info_path = parts / "sim_info.json"
    if not info_path.exists():
        parts.mkdir(parents=True, exist_ok=True)
        info_path.write_text(json.dumps(col.sim_info(), indent=1))
    done = 0

    def on_glance() -> None:
        nonlocal done
        done += 1
        print(f"PROGRESS {done}", flush=True)

    for obj, ix in rows:
        if part_path(parts, obj, ix).is_file():
            continue
        row = col.record_row(spec, obj, ix, on_glance)
        save_row(parts, spec, row)
        node.get_logger().info(
            f"row {spec.objects[obj]} x={spec.x[ix]:+.2f}: "
            f"{int((row.outcome == R.SUCCESS).sum())}/{len(spec.phi)} SUCCESS "
            f"in {row.wall_time:.1f} s")
    return 0

if __name__ == "__main__":
    sys.exit(main())
