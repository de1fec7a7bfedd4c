"""`dataset_forces`: the peak contact force of every glance in a dataset, as a picture and
figures (the peak must stay <= 1.2 x the 15 N force stop on every grid pose).

    dataset_forces [--dataset FILE] [--out docs/dataset_forces.png] [--stop 15] [--bound 1.2]

One heat map per object (columns x, rows phi, as in dataset_atlas) with the poses above the
bound boxed, and a histogram of all peaks with the stop and the bound drawn in. The peaks are
the dataset's: |F - F_free| at the 125 Hz samples the nodes see, over Go Down and Go Up.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .dataset import OUTCOME_NAMES, SUCCESS, DatasetError, load_dataset
from .paths import default_dataset_path

MAX_FORCE = 15.0  # N: glance_controller.yaml's max_force, the stop the bound is relative to


@dataclass(frozen=True)
class ForceFigures:
    """What the picture's title says, for notes and tests."""

    glances: int
    bound: float  # N
    over: list[tuple[str, float, float, str, float]]  # (object, x, phi/pi, outcome, peak N)
    worst: float  # N
    p99: float  # N
    success_median: float  # N: the pad's own contact force at the event glances

    def line(self) -> str:
        return (f"{len(self.over)} of {self.glances} glances above {self.bound:g} N, worst "
                f"{self.worst:.1f} N, p99 {self.p99:.1f} N, SUCCESS median "
                f"{self.success_median:.1f} N")


def force_figures(ds, stop: float = MAX_FORCE, bound: float = 1.2) -> ForceFigures:
    peak = np.asarray(ds.peak_force, dtype=float)
    limit = stop * bound
    over = [(ds.objects[o], float(ds.x[ix]), float(ds.phi[ip] / np.pi),
             OUTCOME_NAMES[int(ds.outcome[o, ix, ip])], float(peak[o, ix, ip]))
            for o, ix, ip in zip(*np.nonzero(peak > limit), strict=True)]
    ok = peak[ds.outcome == SUCCESS]
    return ForceFigures(int(peak.size), limit, sorted(over, key=lambda r: -r[4]),
                        float(peak.max()), float(np.percentile(peak, 99)),
                        float(np.median(ok)) if ok.size else float("nan"))


def render_forces(ds, out: Path, stop: float = MAX_FORCE, bound: float = 1.2) -> ForceFigures:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    figs = force_figures(ds, stop, bound)
    n_obj = len(ds.objects)
    fig, axes = plt.subplots(1, n_obj + 1, figsize=(3.1 * (n_obj + 1), 3.6), dpi=110,
                             layout="constrained")
    dx, dphi = ds.x[1] - ds.x[0], (ds.phi[1] - ds.phi[0]) / np.pi
    # pixel centres on the grid values; phi -0.3 pi at the top, as in dataset_atlas
    extent = (ds.x[0] - dx / 2, ds.x[-1] + dx / 2, ds.phi[-1] / np.pi + dphi / 2,
              ds.phi[0] / np.pi - dphi / 2)
    vmax = max(figs.bound * 1.5, 1.0)
    im = None
    for o, name in enumerate(ds.objects):
        ax = axes[o]
        im = ax.imshow(ds.peak_force[o].T, cmap="magma", vmin=0.0, vmax=vmax, aspect="auto",
                       extent=extent, interpolation="nearest")
        for ix, ip in zip(*np.nonzero(ds.peak_force[o] > figs.bound), strict=True):
            ax.add_patch(Rectangle((ds.x[ix] - dx / 2, ds.phi[ip] / np.pi - dphi / 2), dx, dphi,
                                   fill=False, edgecolor="cyan", linewidth=1.2))
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("x", fontsize=8)
        if o == 0:
            ax.set_ylabel("phi / pi", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.colorbar(im, ax=axes[n_obj - 1], fraction=0.08, pad=0.02).set_label(
        "peak |F - F_free| (N)", fontsize=8)
    ax = axes[-1]
    bins = np.arange(0.0, max(vmax, figs.worst) + 1.0, 0.5)
    ax.hist(np.asarray(ds.peak_force).ravel(), bins=bins, color="0.35", log=True)
    ax.axvline(stop, color="orange", linewidth=1, label=f"stop {stop:g} N")
    ax.axvline(figs.bound, color="red", linewidth=1, label=f"bound {figs.bound:g} N")
    ax.set_xlabel("peak force (N)", fontsize=8)
    ax.set_ylabel("glances", fontsize=8)
    ax.legend(fontsize=7)
    ax.tick_params(labelsize=7)
    fig.suptitle(f"Peak contact force per glance: {figs.line()} (boxed)", fontsize=9)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")
    plt.close(fig)
    return figs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="dataset_forces", description=__doc__.split("\n")[0])
    parser.add_argument("--dataset", default=None, help="dataset file (default: shipped)")
    parser.add_argument("--out", default="docs/dataset_forces.png")
    parser.add_argument("--stop", type=float, default=MAX_FORCE, help="force stop (N)")
    parser.add_argument("--bound", type=float, default=1.2, help="bound, x the stop")
    args = parser.parse_args(argv)
    if not (args.stop > 0 and args.bound > 0):
        parser.error("--stop and --bound must be positive")
    try:
        ds = load_dataset(args.dataset or default_dataset_path())
    except DatasetError as exc:
        print(f"dataset_forces: error: {exc}", file=sys.stderr)
        return 2
    figs = render_forces(ds, Path(args.out), args.stop, args.bound)
    print(f"dataset_forces: wrote {args.out}: {figs.line()}")
    for name, x, phi, outcome, peak in figs.over:
        print(f"  {name} x={x:+.2f} phi={phi:+.3f}pi {outcome} {peak:.1f} N")
    return 0


if __name__ == "__main__":
    sys.exit(main())
