"""The tactile image as viewers can draw it, without ROS: a grey image and cubes on the pad.

Input: the contract's image (docs/driver_contract.md, C3): ``rows x cols`` float32, normalised
pressure in [0, 1], ``image[i, j]`` the taxel at x = (cols/2 - 0.5 - j) * pitch_x,
y = (rows/2 - 0.5 - i) * pitch_y in ``myrmex_sensor``. The pad's extent comes from the robot
description (the box of robot.yaml's ``pad_body`` whose outer face holds the tool site: the
80 x 80 mm sensing face of the MJCF), the pitch is that extent over the taxel count, so no
geometry is restated here.

- ``to_mono8``: 0..255 from [0, 1], enlarged ``upscale`` times by nearest neighbour (16 x 16
  pixels are too few for image panels, which smooth them away).
- ``cube_list``: one cube per taxel on the pad face, lifted out of the face (+z) by
  ``max_height * pressure`` and coloured by pressure (black -> red -> yellow -> white). A
  CUBE_LIST marker has one scale for all its cubes, so pressure moves a cube rather than
  stretching it.

A bad image (shape, non-finite or out-of-range values) raises ValueError: the views refuse
it rather than draw a clamped one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from haptic_common.validation import check_pressure_image
from haptic_description.robot import RobotConfig, default_robot

CUBE_FILL = 0.9  # fraction of the pitch a cube covers, so neighbouring taxels stay apart
CUBE_THICKNESS = 0.001  # m


@dataclass(frozen=True)
class PadGeometry:
    """The sensing face: its full extent along the sensor's x and y (m)."""

    size_x: float
    size_y: float

    @classmethod
    def from_description(cls, robot: RobotConfig | None = None,
                         description: str | Path | None = None) -> PadGeometry:
        """The box of ``pad_body`` whose +z face is centred on the tool site."""
        robot = robot or default_robot()
        path = description or robot.description_file()
        m = mujoco.MjModel.from_xml_path(str(path))
        site = m.site(robot.robot["tool_site"])
        body = m.body(robot.robot["pad_body"]).id
        for g in range(m.ngeom):
            pos, size = m.geom_pos[g], m.geom_size[g]
            face = pos + np.array([0.0, 0.0, size[2]])
            if (m.geom_bodyid[g] == body and int(m.geom_type[g]) == mujoco.mjtGeom.mjGEOM_BOX
                    and int(site.bodyid[0]) == body and np.allclose(face, site.pos, atol=1e-9)
                    and np.allclose(m.geom_quat[g], [1, 0, 0, 0])):
                return cls(2.0 * float(size[0]), 2.0 * float(size[1]))
        raise ValueError(f"{path}: no box of body {robot.robot['pad_body']!r} has its face at "
                         f"site {site.name!r}")


def check_image(image: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """The image as float array if it is a ``rows x cols`` pressure image in [0, 1]."""
    return check_pressure_image(image, rows, cols)


def to_mono8(image: np.ndarray, upscale: int = 1) -> np.ndarray:
    """uint8 image 0..255, each taxel an ``upscale`` x ``upscale`` block."""
    if upscale < 1:
        raise ValueError(f"upscale must be >= 1, got {upscale}")
    grey = np.rint(np.asarray(image, dtype=float) * 255.0).astype(np.uint8)
    return np.repeat(np.repeat(grey, upscale, axis=0), upscale, axis=1)


def taxel_centres(rows: int, cols: int, pad: PadGeometry) -> np.ndarray:
    """(rows, cols, 2) x, y of each taxel centre in the sensor frame (the contract's order)."""
    px, py = pad.size_x / cols, pad.size_y / rows
    j, i = np.meshgrid(np.arange(cols), np.arange(rows))
    return np.stack([(cols / 2 - 0.5 - j) * px, (rows / 2 - 0.5 - i) * py], axis=-1)


def pressure_colours(image: np.ndarray) -> np.ndarray:
    """(..., 4) RGBA of each pressure: the 'hot' ramp, opaque."""
    p = np.asarray(image, dtype=float)[..., None]
    rgb = np.clip(3.0 * p - np.array([0.0, 1.0, 2.0]), 0.0, 1.0)
    return np.concatenate([rgb, np.ones_like(p)], axis=-1)


@dataclass(frozen=True)
class CubeList:
    """What one CUBE_LIST marker needs: cube size, centres (N, 3), colours (N, 4)."""

    scale: tuple[float, float, float]
    points: np.ndarray
    colours: np.ndarray


def cube_list(image: np.ndarray, pad: PadGeometry, max_height: float) -> CubeList:
    """One cube per taxel, row-major (taxel [i, j] is entry i * cols + j)."""
    rows, cols = image.shape
    xy = taxel_centres(rows, cols, pad).reshape(-1, 2)
    z = CUBE_THICKNESS / 2 + max_height * np.asarray(image, dtype=float).reshape(-1)
    scale = (CUBE_FILL * pad.size_x / cols, CUBE_FILL * pad.size_y / rows, CUBE_THICKNESS)
    return CubeList(scale, np.column_stack([xy, z]), pressure_colours(image).reshape(-1, 4))
