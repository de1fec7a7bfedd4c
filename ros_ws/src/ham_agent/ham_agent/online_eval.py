"""The paper's online evaluation (Fig. 4, right), as plain data: the plan of presentations and
the table, CSV and plot of what the graph answered. `ham_online_eval` (haptic_bringup) runs the
plan through the graph; nothing here needs ROS.

Protocol: for each glance count, each object is presented `presentations` times in each of
`trials` trials; a trial's accuracy is over its 4 x presentations identifications, and the
table gives the mean and spread over the trials. The simulator is deterministic in lockstep, so
without placement jitter or a sampling policy a presentation repeats the last one (only the
arm's starting posture differs): jitter draws each placement's offset and yaw (seeded).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

# Fig. 4 (right) of the paper, as its text states them (percent; None: not stated)
PAPER_ONLINE = {1: "> 80", 2: "~ 90", 3: "~ 94", 8: "> 99", 10: "~ 98"}


class EvalError(ValueError):
    """A bad plan option (the CLI prints it and exits 2)."""


@dataclass(frozen=True)
class Jitter:
    """Placement jitter: offsets uniform in [-dx, dx], [-dy, dy] (m), yaw in [-dyaw, dyaw]
    (rad), in the zone's frame."""

    dx: float = 0.0
    dy: float = 0.0
    dyaw: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise EvalError(f"jitter {f.name} must be finite and >= 0, got {v!r}")
        if self.dx > 0.05 or self.dy > 0.05 or self.dyaw > math.pi:
            raise EvalError(f"jitter {self} is beyond +-5 cm / +-pi: the object would leave "
                            "the zone")

    @classmethod
    def parse(cls, text: str) -> Jitter:
        """'DX,DY,DYAW_DEG' (m, m, degrees), e.g. '0.01,0.01,5'."""
        parts = text.split(",")
        if len(parts) != 3:
            raise EvalError(f"--jitter must be DX,DY,DYAW_DEG (m, m, deg), got {text!r}")
        try:
            dx, dy, dyaw = (float(p) for p in parts)
        except ValueError as exc:
            raise EvalError(f"--jitter must be three numbers, got {text!r}") from exc
        return cls(dx, dy, math.radians(dyaw))

    @property
    def on(self) -> bool:
        return self.dx > 0 or self.dy > 0 or self.dyaw > 0


@dataclass(frozen=True)
class Presentation:
    """One identification: place `obj` (with its offsets) in `zone`, identify with `glances`."""

    index: int
    glances: int
    trial: int
    obj: str
    repeat: int
    zone: str
    dx: float
    dy: float
    dyaw: float
    confidence: float = 0.0


@dataclass
class Answer:
    """What the graph answered for one presentation."""

    index: int
    label: str
    probability: float
    glances_used: int
    outcomes: list[int]
    wall_time: float
    success: bool
    message: str = ""


def plan(objects: Sequence[str], glances: Iterable[int], trials: int, presentations: int,
         zone: str, jitter: Jitter = Jitter(), seed: int = 0,
         confidence: float = 0.0) -> list[Presentation]:
    """Every presentation of the protocol, in order: glance count, trial, then the objects
    interleaved (object 1, 2, 3, 4, 1, ...), so consecutive identifications differ."""
    glances = list(glances)
    if not objects:
        raise EvalError("no objects to present")
    if not glances or any(not 1 <= g <= 10 for g in glances) or len(set(glances)) != len(glances):
        raise EvalError(f"glance counts must be distinct, in 1..10, got {glances}")
    if trials < 1 or presentations < 1:
        raise EvalError(f"trials and presentations must be >= 1, got {trials}, {presentations}")
    if not (math.isfinite(confidence) and 0.0 <= confidence <= 1.0):
        raise EvalError(f"confidence must be in [0, 1] (0 = all glances), got {confidence}")
    rng = np.random.default_rng(seed)
    out = []
    for g in glances:
        for t in range(trials):
            for r in range(presentations):
                for obj in objects:
                    u = rng.uniform(-1.0, 1.0, 3)
                    out.append(Presentation(len(out), g, t, obj, r, zone,
                                            float(u[0] * jitter.dx), float(u[1] * jitter.dy),
                                            float(u[2] * jitter.dyaw), confidence))
    return out


CSV_FIELDS = [f.name for f in fields(Presentation)] + [
    f.name for f in fields(Answer) if f.name != "index"] + ["correct"]


def csv_row(p: Presentation, a: Answer) -> dict[str, object]:
    row = {**asdict(p), **{k: v for k, v in asdict(a).items() if k != "index"}}
    row["outcomes"] = " ".join(map(str, a.outcomes))
    row["correct"] = int(a.success and a.label == p.obj)
    return row


def _flag(v: object) -> bool:
    return v in (True, 1, "1", "True", "true")


def read_csv(path: Path) -> list[dict[str, object]]:
    """The rows of an earlier run's results.csv (for a resumed run)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        if set(r) != set(CSV_FIELDS):
            raise EvalError(f"{path}: columns {sorted(r)} are not this tool's "
                            f"({sorted(CSV_FIELDS)})")
    return rows


def write_csv(path: Path, rows: Iterable[Mapping[str, object]]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        w.writeheader()
        w.writerows(rows)


def summarize(rows: Sequence[Mapping[str, object]]) -> list[dict[str, float]]:
    """Per glance count: accuracy mean and standard deviation over trials, mean glances used,
    mean wall time per identification, and how many identifications failed to answer."""
    out = []
    for g in sorted({int(r["glances"]) for r in rows}):
        mine = [r for r in rows if int(r["glances"]) == g]
        trials = sorted({int(r["trial"]) for r in mine})
        acc = [np.mean([int(r["correct"]) for r in mine if int(r["trial"]) == t])
               for t in trials]
        out.append({"glances": g, "accuracy": float(np.mean(acc)),
                    "accuracy_std": float(np.std(acc)), "trials": len(trials),
                    "identifications": len(mine),
                    "mean_glances_used": float(np.mean([int(r["glances_used"]) for r in mine])),
                    "mean_wall_time": float(np.mean([float(r["wall_time"]) for r in mine])),
                    "failed": sum(not _flag(r["success"]) for r in mine)})
    return out


def table(summary: Sequence[Mapping[str, float]]) -> str:
    lines = ["| glances | accuracy (mean +- sd over trials) | paper | mean glances used | "
             "s per identification |", "|---:|---:|---:|---:|---:|"]
    for s in summary:
        paper = PAPER_ONLINE.get(int(s["glances"]))
        lines.append(f"| {int(s['glances'])} | {s['accuracy'] * 100:.1f} +- "
                     f"{s['accuracy_std'] * 100:.1f} % | {paper + ' %' if paper else '-'} | "
                     f"{s['mean_glances_used']:.2f} | {s['mean_wall_time']:.2f} |")
    return "\n".join(lines)


def plot(summary: Sequence[Mapping[str, float]], out: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=110)
    g = [int(s["glances"]) for s in summary]
    ax.errorbar(g, [s["accuracy"] * 100 for s in summary],
                yerr=[s["accuracy_std"] * 100 for s in summary], fmt="o-", capsize=3,
                label="through the graph (mean +- sd over trials)")
    paper = {k: float(v.split()[-1]) for k, v in PAPER_ONLINE.items()}
    ax.plot(list(paper), list(paper.values()), "ks", mfc="none", label="paper (Fig. 4, as stated)")
    ax.set_xlabel("glances")
    ax.set_ylabel("accuracy (%)")
    ax.set_xticks(range(1, 11))
    ax.set_ylim(min(75.0, min(s["accuracy"] * 100 for s in summary) - 5), 100.5)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def write_outputs(out: Path, rows: Sequence[Mapping[str, object]], meta: Mapping[str, object],
                  title: str) -> list[dict[str, float]]:
    """results.csv, summary.json, table.md and accuracy.png in `out`; returns the summary."""
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "results.csv", rows)
    summary = summarize(rows)
    (out / "summary.json").write_text(json.dumps({"meta": dict(meta), "summary": summary},
                                                 indent=1))
    (out / "table.md").write_text(table(summary) + "\n")
    plot(summary, out / "accuracy.png", title)
    return summary
