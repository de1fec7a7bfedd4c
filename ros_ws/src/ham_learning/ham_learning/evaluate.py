"""`ham_eval`: evaluate shipped checkpoints on the dataset; `ham_plot`: learning curves and
where the policy glances.

    ham_eval [--models DIR] [--dataset FILE]        # markdown table: learned vs random poses
    ham_eval --stop-when-sure [--plot FILE]         # accuracy vs mean glances per confidence
    ham_plot [--models DIR] [--out docs/]           # learning_curves.png, glance_heatmap.png

Evaluation is the paper's protocol: 100 batches of 64 episodes, every object 16 times per
batch, poses sampled from each model's policy (the random-pose models: uniform poses).
Stop when sure: the same episodes of each learned model, each answered at its first glance
whose top probability reaches the confidence (at most the model's glance count).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from haptic_dataset.dataset import DatasetError, load_dataset
from haptic_dataset.lookup import PHI_SCALE, GlanceTable
from haptic_dataset.paths import default_dataset_path

from .checkpoint import CheckpointError, load_checkpoint
from .paths import default_models_dir, metrics_path, model_name
from .rollouts import evaluate_policy, evaluation_beliefs, stop_when_sure

GLANCES = range(1, 11)
CONFIDENCES = (0.9, 0.95, 0.99, 0.995, 0.998, 0.999, 0.9995, 0.9999)


def evaluate_dir(models: Path, table: GlanceTable, batches: int = 100) -> dict[str, dict]:
    out: dict[str, dict] = {}
    for n in GLANCES:
        for rnd in (False, True):
            path = models / model_name(n, rnd)
            if not path.is_file():
                continue
            model, meta = load_checkpoint(path)
            if list(meta.get("objects", [])) != list(table.objects):
                raise CheckpointError(f"{path}: trained on objects {meta.get('objects')}, "
                                      f"dataset has {list(table.objects)}")
            out[path.name] = {"glances": n, "random": rnd,
                              **evaluate_policy(model, table, n, rnd, batches=batches)}
    return out


def stop_when_sure_curves(models: Path, table: GlanceTable, glances: Sequence[int] = GLANCES,
                          confidences: Sequence[float] = CONFIDENCES, batches: int = 100
                          ) -> list[dict[str, float]]:
    """Per learned model and confidence: accuracy and mean glances used; the fixed-count
    answer of each model is its row with confidence 1 (never sure early)."""
    rows = []
    for n in glances:
        path = models / model_name(n, False)
        if not path.is_file():
            continue
        model, _ = load_checkpoint(path)
        runs = evaluation_beliefs(model, table, n, False, batches=batches)
        labels = torch.cat([lab for lab, _ in runs])
        beliefs = torch.cat([lp for _, lp in runs])
        for c in (*confidences, 1.0 + 1e-9):
            acc, used = stop_when_sure(beliefs, labels, c)
            rows.append({"glances": n, "confidence": min(c, 1.0), "accuracy": acc,
                         "mean_glances": used})
    return rows


def best_stop_rule(rows: Sequence[dict[str, float]], accuracy: float = 0.995
                   ) -> dict[str, float] | None:
    """The rule (model, confidence) with the fewest mean glances among those that reach
    `accuracy` and beat every fixed-count model's accuracy they do not out-glance."""
    fixed = [r for r in rows if r["confidence"] >= 1.0]
    good = [r for r in rows if r["confidence"] < 1.0 and r["accuracy"] >= accuracy
            and all(r["accuracy"] >= f["accuracy"] for f in fixed
                    if f["mean_glances"] <= r["mean_glances"])]
    return min(good, key=lambda r: (r["mean_glances"], -r["accuracy"])) if good else None


def stop_table(rows: Sequence[dict[str, float]]) -> str:
    lines = ["| model | confidence | accuracy | mean glances |", "|---:|---:|---:|---:|"]
    for r in rows:
        c = "fixed" if r["confidence"] >= 1.0 else f"{r['confidence']:g}"
        lines.append(f"| {r['glances']} | {c} | {r['accuracy'] * 100:.2f} % | "
                     f"{r['mean_glances']:.2f} |")
    return "\n".join(lines)


def plot_stop_when_sure(rows: Sequence[dict[str, float]], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=110)
    cmap = plt.get_cmap("viridis")
    fixed = sorted((r for r in rows if r["confidence"] >= 1.0), key=lambda r: r["glances"])
    ax.plot([r["mean_glances"] for r in fixed], [r["accuracy"] * 100 for r in fixed], "k.--",
            label="fixed glance count")
    for n in sorted({r["glances"] for r in rows}):
        own = [r for r in rows if r["glances"] == n and r["confidence"] < 1.0]
        if n > 1 and own:
            ax.plot([r["mean_glances"] for r in own], [r["accuracy"] * 100 for r in own], "o-",
                    ms=3, color=cmap((n - 1) / 9), label=f"{n}-glance model, stop when sure")
    best = best_stop_rule(rows)
    if best:
        ax.plot(best["mean_glances"], best["accuracy"] * 100, "r*", ms=12,
                label=f"default: {best['glances']} glances, p >= {best['confidence']:g}")
    ax.set_xlabel("mean glances used")
    ax.set_ylabel("accuracy (%)")
    ax.set_ylim(max(90.0, min(r["accuracy"] * 100 for r in rows) - 0.5), 100.1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def results_table(results: dict[str, dict]) -> str:
    lines = ["| glances | HAM (learned poses) | random poses |", "|---:|---:|---:|"]
    for n in GLANCES:
        cells = [f"{results[k]['accuracy'] * 100:.1f} %" if k in results else "-"
                 for k in (model_name(n, False), model_name(n, True))]
        if cells != ["-", "-"]:
            lines.append(f"| {n} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


def plot_curves(models: Path, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), dpi=110, sharey=True)
    cmap = plt.get_cmap("viridis")
    for ax, rnd in zip(axes, (False, True), strict=True):
        for n in GLANCES:
            p = metrics_path(models / model_name(n, rnd))
            if not p.is_file():
                continue
            curve = json.loads(p.read_text())["curve"]
            ax.plot([c["step"] for c in curve], [c["accuracy"] for c in curve],
                    color=cmap((n - 1) / 9), label=f"{n}")
        ax.set_title("HAM, learned glance poses" if not rnd else "same model, random poses")
        ax.set_xlabel("training step (batch 64)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("accuracy (100 balanced test batches)")
    axes[0].axhline(0.25, color="0.6", ls=":", lw=1)
    axes[1].axhline(0.25, color="0.6", ls=":", lw=1)
    axes[1].legend(title="glances", ncol=2, fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


@torch.inference_mode()
def plot_heatmap(models: Path, table: GlanceTable, out: Path, glances: int = 10,
                 episodes: int = 400) -> Path:
    """Where the learned policy glances, per object (all glances of `episodes` episodes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    model, _ = load_checkpoint(models / model_name(glances, False))
    gen = torch.Generator().manual_seed(7)
    n_obj = table.classes
    fig, axes = plt.subplots(1, n_obj, figsize=(3.2 * n_obj, 3.2), dpi=110, sharey=True)
    sensor = lambda labels, pose: table(labels, pose[:, 0], pose[:, 1])  # noqa: E731
    edges_x = np.linspace(-1, 1, 22)
    for o, ax in enumerate(np.atleast_1d(axes)):
        labels = torch.full((episodes,), o, dtype=torch.long)
        ep = model(sensor, labels, glances, generator=gen)
        poses = ep.poses.reshape(-1, 2).numpy()
        hist, _, _ = np.histogram2d(poses[:, 1] * PHI_SCALE / np.pi, poses[:, 0],
                                    bins=[np.linspace(-0.3, 0.3, 22), edges_x])
        ax.imshow(hist, origin="lower", extent=[-1, 1, -0.3, 0.3], aspect="auto",
                  cmap="magma")
        first = ep.poses[0, 0].numpy()
        ax.plot(first[0], first[1] * PHI_SCALE / np.pi, "c+", ms=10, mew=2)
        ax.set_title(table.objects[o], fontsize=9)
        ax.set_xlabel("x (zone frame)")
    np.atleast_1d(axes)[0].set_ylabel("phi / pi")
    fig.suptitle(f"Where the {glances}-glance policy touches ({episodes} episodes per object; "
                 "+ = first glance)", fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def _load(args) -> tuple[Path, GlanceTable]:
    ds = load_dataset(args.dataset or default_dataset_path())
    return Path(args.models) if args.models else default_models_dir(), GlanceTable(ds)


def main_eval(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ham_eval", description=__doc__.split("\n")[0])
    parser.add_argument("--models", default=None)
    parser.add_argument("--dataset", default=None)
    parser.add_argument("--batches", type=int, default=100)
    parser.add_argument("--json", default=None, help="also write the results here")
    parser.add_argument("--stop-when-sure", action="store_true",
                        help="accuracy vs mean glances when an identification stops at a "
                             "confidence (each learned model, confidences "
                             f"{', '.join(map(str, CONFIDENCES))})")
    parser.add_argument("--plot", default=None, help="with --stop-when-sure: the curve's PNG")
    args = parser.parse_args(argv)
    if args.batches < 1:
        parser.error(f"--batches must be >= 1, got {args.batches}")
    if args.plot and not args.stop_when_sure:
        parser.error("--plot needs --stop-when-sure")
    if args.stop_when_sure:
        return _main_stop(args)
    try:
        models, table = _load(args)
        results = evaluate_dir(models, table, args.batches)
    except (DatasetError, CheckpointError) as exc:
        print(f"ham_eval: error: {exc}", file=sys.stderr)
        return 2
    if not results:
        print(f"ham_eval: error: no checkpoints in {models}", file=sys.stderr)
        return 2
    print(results_table(results))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


def _main_stop(args) -> int:
    try:
        models, table = _load(args)
        rows = stop_when_sure_curves(models, table, batches=args.batches)
    except (DatasetError, CheckpointError) as exc:
        print(f"ham_eval: error: {exc}", file=sys.stderr)
        return 2
    if not rows:
        print(f"ham_eval: error: no learned checkpoints in {models}", file=sys.stderr)
        return 2
    print(stop_table(rows))
    best = best_stop_rule(rows)
    print("\nbest rule (>= 99.5 %, fewest glances): " + (
        f"{best['glances']}-glance model, confidence {best['confidence']:g}: "
        f"{best['accuracy'] * 100:.2f} % with {best['mean_glances']:.2f} glances" if best
        else "none reaches 99.5 %"))
    if args.plot:
        print(f"ham_eval: wrote {plot_stop_when_sure(rows, Path(args.plot))}")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "best": best}, indent=1))
    return 0


def main_plot(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ham_plot", description=__doc__.split("\n")[0])
    parser.add_argument("--models", default=None)
    parser.add_argument("--dataset", default=None)
    parser.add_argument("--out", default="docs", help="directory for the PNGs")
    parser.add_argument("--glances", type=int, default=10, help="model for the heat map")
    args = parser.parse_args(argv)
    try:
        models, table = _load(args)
        out = Path(args.out)
        print(f"ham_plot: wrote {plot_curves(models, out / 'learning_curves.png')}")
        print(f"ham_plot: wrote "
              f"{plot_heatmap(models, table, out / 'glance_heatmap.png', args.glances)}")
    except (DatasetError, CheckpointError) as exc:
        print(f"ham_plot: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main_eval())
