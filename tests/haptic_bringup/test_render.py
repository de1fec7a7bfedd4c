"""The render command writes a real scene PNG (offscreen MuJoCo, EGL)."""

import os
import subprocess
import sys

import pytest


def test_render_writes_a_scene_png(tmp_path):
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    out = subprocess.run(
        [sys.executable, "-m", "haptic_bringup.render", "--out", str(tmp_path), "--no-atlas"],
        capture_output=True, text=True, timeout=120, env=env,
    )
    if out.returncode != 0 and "gl" in out.stderr.lower() and "context" in out.stderr.lower():
        pytest.skip(f"no offscreen GL here: {out.stderr[-300:]}")
    assert out.returncode == 0, out.stderr
    png = (tmp_path / "scene.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
