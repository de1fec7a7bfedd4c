"""`bag_export BAG --out DIR`: a session as files a spreadsheet or a paper figure can use.

    DIR/glances.csv            one row per glance (from glance/state): id, zone, x, phi,
                               start/end bag time, final state, outcome, message (also printed)
    DIR/<topic>.csv            wrench (WrenchStamped) and joint states (JointState) topics:
                               bag time, header stamp, frame and the values, one row per message
    DIR/<topic>.csv            tactile images: bag time, stamp, max, then the 16 x 16 taxels
    DIR/<topic>/NNNNNN.png     tactile images as PNG (x8 nearest-neighbour, 0..1 -> 0..255):
                               `--png contact` (default: frames with a taxel >= 0.05), all, none

Topics are found by message type, so remapped names export too. Decoding is rosbags' (from the
definitions in the bag), so any bag of these standard types exports, not only ours.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .bag_reader import BagError, reader

PNG_SCALE = 8
CONTACT_LEVEL = 0.05  # a taxel at 5 % of full scale: the frame shows a contact
GLANCE_STATES = {0: "IDLE", 1: "TO_POS", 2: "GO_DOWN", 3: "GO_UP", 4: "DONE", 5: "FAILED"}
OUTCOMES = {0: "SUCCESS", 1: "HIGH_FORCE", 2: "DEVIATION", 3: "NO_CONTACT", 4: "TIMEOUT",
            5: "INVALID", 6: "BUSY", 7: "ERROR", 8: "CANCELED", 9: "STALLED",
            255: ""}


def topic_file(topic: str) -> str:
    return topic.strip("/").replace("/", "__") or "root"


def _stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def image_array(msg) -> np.ndarray:
    """A 32FC1 / mono8 sensor_msgs/Image as a float array in [0, 1]."""
    data = np.asarray(msg.data, dtype=np.uint8)
    if msg.encoding == "32FC1":
        arr = data.view("<f4" if not msg.is_bigendian else ">f4").astype(np.float32)
    elif msg.encoding == "mono8":
        arr = data.astype(np.float32) / 255.0
    else:
        raise ValueError(f"unsupported image encoding {msg.encoding!r}")
    return arr.reshape(msg.height, msg.width)


def write_png(path: Path, image: np.ndarray, scale: int = PNG_SCALE) -> None:
    from PIL import Image  # matplotlib's dependency; only needed for PNG export

    grey = (np.clip(image, 0.0, 1.0) * 255).astype(np.uint8)
    big = np.kron(grey, np.ones((scale, scale), dtype=np.uint8))
    Image.fromarray(big, mode="L").save(path)


@dataclass
class Glance:
    """One glance reassembled from its glance/state transitions."""

    glance_id: int
    zone: str
    x: float
    phi: float
    start_ns: int
    end_ns: int = 0
    state: str = ""
    outcome: str = ""
    message: str = ""
    states: list[str] = field(default_factory=list)


def glances_from_states(states: Iterable[tuple[int, object]]) -> list[Glance]:
    """Glances (in order of id) from (bag time, GlanceState) pairs."""
    glances: dict[int, Glance] = {}
    for stamp, msg in states:
        g = glances.get(msg.glance_id)
        if g is None:
            g = glances[msg.glance_id] = Glance(msg.glance_id, msg.zone, msg.x, msg.phi, stamp)
        name = GLANCE_STATES.get(msg.state, str(msg.state))
        g.states.append(name)
        g.state = name
        if name in ("DONE", "FAILED"):
            g.end_ns = stamp
            g.outcome = OUTCOMES.get(msg.outcome, str(msg.outcome))
            g.message = msg.message
    return [glances[k] for k in sorted(glances)]


def format_glances(glances: Sequence[Glance], t0: int) -> str:
    rows = [f"{'id':>4}  {'zone':<8} {'x':>7} {'phi':>7}  {'t [s]':>7} {'dur [s]':>7}  "
            f"{'outcome':<11} message"]
    for g in glances:
        dur = (g.end_ns - g.start_ns) / 1e9 if g.end_ns else float("nan")
        rows.append(f"{g.glance_id:>4}  {g.zone:<8} {g.x:7.3f} {g.phi:7.3f}  "
                    f"{(g.start_ns - t0) / 1e9:7.2f} {dur:7.2f}  {g.outcome or g.state:<11} "
                    f"{g.message}")
    return "\n".join(rows)


def export(bag_path: Path, out: Path, png: str = "contact") -> dict[str, int]:
    """Write the files; returns rows written per file name."""
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, int] = {}
    writers: dict[str, csv.writer] = {}
    files = []
    states: list[tuple[int, object]] = []
    frames: dict[str, int] = {}

    def rows(name: str, header: Sequence[str]):
        if name not in writers:
            f = (out / name).open("w", newline="")
            files.append(f)
            writers[name] = csv.writer(f)
            writers[name].writerow(header)
            written[name] = 0
        written[name] += 1
        return writers[name]

    try:
        with reader(bag_path) as bag:
            t0 = bag.start_time if bag.message_count else 0
            for conn, stamp, data in bag.messages():
                kind = conn.msgtype
                if kind not in ("haptic_msgs/msg/GlanceState", "geometry_msgs/msg/WrenchStamped",
                                "sensor_msgs/msg/JointState", "sensor_msgs/msg/Image"):
                    continue
                msg = bag.deserialize(data, kind)
                name = topic_file(conn.topic)
                if kind == "haptic_msgs/msg/GlanceState":
                    states.append((stamp, msg))
                elif kind == "geometry_msgs/msg/WrenchStamped":
                    f, t = msg.wrench.force, msg.wrench.torque
                    rows(f"{name}.csv", ["bag_time_ns", "stamp", "frame_id", "fx", "fy", "fz",
                                          "tx", "ty", "tz"]).writerow(
                        [stamp, _stamp(msg.header), msg.header.frame_id,
                         f.x, f.y, f.z, t.x, t.y, t.z])
                elif kind == "sensor_msgs/msg/JointState":
                    header = ["bag_time_ns", "stamp"] + [f"{k}_{j}" for k in
                              ("position", "velocity", "effort") for j in msg.name]
                    rows(f"{name}.csv", header).writerow(
                        [stamp, _stamp(msg.header), *msg.position, *msg.velocity, *msg.effort])
                else:
                    try:
                        img = image_array(msg)
                    except ValueError:
                        continue
                    header = ["bag_time_ns", "stamp", "max"] + [
                        f"p{r}_{c}" for r in range(img.shape[0]) for c in range(img.shape[1])]
                    rows(f"{name}.csv", header).writerow(
                        [stamp, _stamp(msg.header), float(img.max()),
                         *np.round(img.ravel(), 6)])
                    index = frames.get(name, 0)
                    frames[name] = index + 1
                    if png == "all" or (png == "contact" and img.max() >= CONTACT_LEVEL):
                        (out / name).mkdir(exist_ok=True)
                        write_png(out / name / f"{index:06d}.png", img)
                        written[f"{name}/*.png"] = written.get(f"{name}/*.png", 0) + 1
    finally:
        for f in files:
            f.close()
    glances = glances_from_states(states)
    with (out / "glances.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["glance_id", "zone", "x", "phi", "start_ns", "end_ns", "state", "outcome",
                    "message"])
        for g in glances:
            w.writerow([g.glance_id, g.zone, g.x, g.phi, g.start_ns, g.end_ns, g.state,
                        g.outcome, g.message])
    written["glances.csv"] = len(glances)
    if glances:
        print(format_glances(glances, t0))
    return written


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bag_export", description=__doc__.split("\n")[0])
    parser.add_argument("bag", help="bag directory or .mcap file")
    parser.add_argument("--out", required=True, help="output directory (created)")
    parser.add_argument("--png", choices=("contact", "all", "none"), default="contact",
                        help="which tactile frames to write as PNG")
    args = parser.parse_args(argv)
    try:
        written = export(Path(args.bag), Path(args.out), args.png)
    except BagError as exc:
        print(f"bag_export: error: {exc}", file=sys.stderr)
        return 2
    for name, n in sorted(written.items()):
        print(f"bag_export: {Path(args.out) / name}: {n} rows" if not name.endswith(".png")
              else f"bag_export: {Path(args.out) / name}: {n} images")
    return 0


if __name__ == "__main__":
    sys.exit(main())
