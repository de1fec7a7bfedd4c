"""Render the scene and a tactile atlas (real simulated glances on each object) to PNG files.

    haptic_sim_render --out DIR [--config world.yaml] [--zone zone_1] [--object house]

Writes DIR/scene.png (the arm pressing the pad on an object, like the paper's Fig. 2) and
DIR/tactile_atlas.png (rows: objects, columns: glances; each image is the Myrmex reading at the
event of a glance run by the stack's own glance state machine and Cartesian controller in a
plain loop, haptic_glance_controller.plain_loop). Offscreen rendering uses EGL unless
MUJOCO_GL is already set.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from haptic_glance_controller.plain_loop import LoopResult
    from haptic_sim.simulator import HapticSimulator

# mujoco picks its GL backend when first imported: choose EGL (headless) before that happens;
# everything that imports mujoco is therefore imported inside the functions below.
os.environ.setdefault("MUJOCO_GL", "egl")

ATLAS_VMAX = 0.5  # colour scale top: at the tactile event the peak is ~0.25 (threshold)
# Glances shown per object: (label, x, phi / pi).
ATLAS_GLANCES: tuple[tuple[str, float, float], ...] = (
    ("top, flat", 0.0, 0.0),
    ("edge, tilted 0.2pi", 0.5, 0.2),
    ("face, tilted 0.25pi", 0.15, 0.25),
    ("flank, tilted -0.1pi", -0.3, -0.1),
)


def render_scene(sim: HapticSimulator, path: Path, width: int, height: int) -> None:
    """Save one RGB frame of the current simulator state from the configured free camera."""
    import mujoco
    from PIL import Image  # matplotlib depends on pillow

    cam_cfg = sim.config.raw["render"]["camera"]
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = cam_cfg["lookat"]
    cam.distance = float(cam_cfg["distance"])
    cam.azimuth = float(cam_cfg["azimuth"])
    cam.elevation = float(cam_cfg["elevation"])
    model = sim.model
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        renderer.update_scene(sim.data, camera=cam)
        Image.fromarray(renderer.render()).save(path)


def glance(sim: HapticSimulator, zone: str, x: float, phi: float,
           until_event: bool = False) -> LoopResult:
    """One glance with the stack's own controllers (default parameters) on `sim`."""
    from haptic_description.kinematics import Kinematics
    from haptic_glance_controller.glance_machine import GlanceMachine
    from haptic_glance_controller.impedance_control import CartesianImpedanceController
    from haptic_glance_controller.plain_loop import run_glance

    ctrl = CartesianImpedanceController(Kinematics(sim.model))
    machine = GlanceMachine(None, sim.config.zones)
    return run_glance(sim, ctrl, machine, zone, x, phi, until_event=until_event)


def describe(r: LoopResult) -> str:
    if r.result is None:
        return "event"
    return f"{r.result.outcome.name} {r.result.event_force:.1f} N"


def render_atlas(sim: HapticSimulator, zone: str, path: Path) -> dict[str, list[LoopResult]]:
    """Run the atlas glances on every object and save the image grid; returns the results."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(sim.config.objects)
    results: dict[str, list[LoopResult]] = {}
    fig, axes = plt.subplots(len(names), len(ATLAS_GLANCES),
                             figsize=(2.6 * len(ATLAS_GLANCES), 2.6 * len(names)), squeeze=False)
    for r, name in enumerate(names):
        sim.reset()
        sim.place_object(name, zone)
        results[name] = []
        for c, (label, x, phi_pi) in enumerate(ATLAS_GLANCES):
            res = glance(sim, zone, x, phi_pi * np.pi)
            results[name].append(res)
            ax = axes[r][c]
            image = res.image if res.image is not None else np.zeros((16, 16))
            ax.imshow(image, vmin=0.0, vmax=ATLAS_VMAX, cmap="inferno",
                      interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{label}\nx={x:+.2f} {describe(res)}", fontsize=7)
            if c == 0:
                ax.set_ylabel(name, fontsize=9)
    fig.suptitle("Myrmex 16x16 pressure at the glance event (colour 0..0.5; columns: zone x ->,"
                 " rows: zone y down; HIGH_FORCE/DEVIATION: a failed glance, no image)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return results


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point (console script haptic_sim_render)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--config", type=Path, default=None, help="world.yaml (default: package)")
    parser.add_argument("--zone", default=None, help="zone to use (default: first in config)")
    parser.add_argument("--object", default="house", help="object under the arm in scene.png")
    parser.add_argument("--no-atlas", action="store_true", help="only render scene.png")
    args = parser.parse_args(argv)

    from haptic_sim.simulator import HapticSimulator

    sim = HapticSimulator(args.config)
    zone = args.zone or next(iter(sim.config.zones))
    if zone not in sim.config.zones:
        parser.error(f"unknown zone {zone!r}; known: {sorted(sim.config.zones)}")
    if args.object not in sim.config.objects:
        parser.error(f"unknown object {args.object!r}; known: {sorted(sim.config.objects)}")
    args.out.mkdir(parents=True, exist_ok=True)
    rcfg = sim.config.raw["render"]

    # Scene: press the pad on the object (tilted, as in Fig. 2) and render at the tactile event.
    others = [z for z in sim.config.zones if z != zone]
    sim.place_object(args.object, zone)
    spare = [n for n in sim.config.objects if n != args.object]
    for other, name in zip(others, spare, strict=False):  # other zones get other objects
        sim.place_object(name, other)
    glance(sim, zone, 0.3, 0.15 * np.pi, until_event=True)
    scene = args.out / "scene.png"
    render_scene(sim, scene, int(rcfg["width"]), int(rcfg["height"]))
    print(f"wrote {scene} (at the glance event, {np.linalg.norm(sim.wrench()[0]):.2f} N at the "
          "F/T sensor)")

    if not args.no_atlas:
        atlas = args.out / "tactile_atlas.png"
        for other in others:
            sim.place_object(None, other)
        results = render_atlas(sim, zone, atlas)
        print(f"wrote {atlas}")
        for name, rs in results.items():
            summary = ", ".join(describe(r) for r in rs)
            print(f"  {name}: {summary}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
