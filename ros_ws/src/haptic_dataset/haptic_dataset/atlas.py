"""`dataset_atlas`: a PNG of the dataset's tactile images per object over a coarse sub-grid.

    dataset_atlas [--dataset FILE] [--out docs/dataset_atlas.png] [--every 8]

One panel per object; in each, columns are x (left to right) and rows phi (top: -0.3 pi), every
`--every`-th grid point. Failed glances are drawn hatched grey with their outcome's initial
(H = HIGH_FORCE, D = DEVIATION, N = NO_CONTACT, T = TIMEOUT, S = STALLED). A bar chart of
outcomes per object sits under each panel's title.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .dataset import OUTCOME_NAMES, SUCCESS, DatasetError, load_dataset
from .paths import default_dataset_path


def render_atlas(ds, out: Path, every: int = 8) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xi = np.arange(0, len(ds.x), every)
    pi_ = np.arange(0, len(ds.phi), every)
    n_obj = len(ds.objects)
    fig = plt.figure(figsize=(3.2 * n_obj, 3.6), dpi=110)
    outer = fig.add_gridspec(1, n_obj, wspace=0.08)
    for o, name in enumerate(ds.objects):
        inner = outer[o].subgridspec(len(pi_), len(xi), wspace=0.05, hspace=0.05)
        ok = float((ds.outcome[o] == SUCCESS).mean())
        for r, ip in enumerate(pi_):
            for c, ix in enumerate(xi):
                ax = fig.add_subplot(inner[r, c])
                code = int(ds.outcome[o, ix, ip])
                if code == SUCCESS:
                    ax.imshow(ds.pressure[o, ix, ip], vmin=0, vmax=1, cmap="inferno",
                              interpolation="nearest")
                else:
                    ax.set_facecolor("0.8")
                    ax.text(0.5, 0.5, OUTCOME_NAMES[code][0], ha="center", va="center",
                            transform=ax.transAxes, fontsize=7, color="0.3")
                ax.set_xticks([])
                ax.set_yticks([])
                if r == len(pi_) - 1:
                    ax.set_xlabel(f"{ds.x[ix]:+.1f}", fontsize=6)
                if c == 0 and o == 0:
                    ax.set_ylabel(f"{ds.phi[ip] / np.pi:+.2f}π", fontsize=6)
                if r == 0 and c == len(xi) // 2:
                    ax.set_title(f"{name}  ({ok:.0%} SUCCESS)", fontsize=9, loc="center")
    fig.suptitle("Tactile images at the event over x (columns) and phi (rows); "
                 "H/D/N/T: failed glance", fontsize=9, y=0.02)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="dataset_atlas", description=__doc__.split("\n")[0])
    parser.add_argument("--dataset", default=None, help="dataset file (default: shipped)")
    parser.add_argument("--out", default="docs/dataset_atlas.png")
    parser.add_argument("--every", type=int, default=8, help="sub-grid step")
    args = parser.parse_args(argv)
    try:
        ds = load_dataset(args.dataset or default_dataset_path())
    except DatasetError as exc:
        print(f"dataset_atlas: error: {exc}", file=sys.stderr)
        return 2
    print(f"dataset_atlas: wrote {render_atlas(ds, Path(args.out), args.every)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
