"""Myrmex tactile image from MuJoCo's ``tactile`` sensor.

The sensor reports, per vertex of a ``plate`` mesh on the pad face, the penetration depth of the
touching object (then two slip speeds, unused here). Its vertex order is not raster order, so the
vertex -> (row, col) map is computed once from the vertex positions in the sensor frame.

Taxel order (16 x 16, 5 mm pitch, 80 x 80 mm), in the sensor frame (site ``myrmex_sensor``:
origin at the face centre, z out of the face):

    image[i, j]  is the taxel centred at  x = (7.5 - j) * pitch,  y = (7.5 - i) * pitch

i.e. column j grows along -x and row i grows along -y: the image is the pad seen from the robot
side, looking through the pad along +z. During a glance (sensor pose from
``kinematics.zone_sensor_pose``: sensor x = -zone x, sensor y = zone y at phi = 0) this is the
view from above with zone x to the right (column 0 at x = -1 side) and zone y up (row 0 on the
+y side), so ``imshow(image)`` shows the object as a camera above the zone would.

Supersampling: the plate has ``supersample`` x more vertices per axis (48 x 48 for 3); depths are
averaged over each ss x ss block, so a thin edge gives a continuous line rather than aliased
dots. Pressure = clip(mean depth / full_scale_depth, 0, 1): with the soft pad, depth x stiffness
behaves like a Winkler-foundation pressure, so depth is a pressure proxy.
"""

from __future__ import annotations

import mujoco
import numpy as np

from .world import TACTILE_GEOM, TACTILE_MESH, TACTILE_SENSOR


def raster_order(xy: np.ndarray, rows: int, cols: int, pitch: float,
                 supersample: int) -> np.ndarray:
    """Vertex index for each fine-grid cell (row-major), from vertex (x, y) in the sensor frame.

    Raises ValueError unless the vertices sit one per fine cell centre.
    """
    fine = pitch / supersample
    nr, nc = rows * supersample, cols * supersample
    jf = nc / 2 - 0.5 - xy[:, 0] / fine
    i_f = nr / 2 - 0.5 - xy[:, 1] / fine
    ji, ii = np.rint(jf).astype(int), np.rint(i_f).astype(int)
    if (len(xy) != nr * nc or np.abs(jf - ji).max() > 0.05 or np.abs(i_f - ii).max() > 0.05
            or ji.min() < 0 or ii.min() < 0 or ji.max() >= nc or ii.max() >= nr):
        raise ValueError("tactile mesh vertices do not form the expected taxel grid")
    order = np.full(nr * nc, -1, dtype=int)
    order[ii * nc + ji] = np.arange(len(xy))
    if (order < 0).any():
        raise ValueError("tactile mesh vertices leave taxel cells empty")
    return order


def block_reduce(fine: np.ndarray, supersample: int, mode: str = "mean") -> np.ndarray:
    """Reduce a (rows*ss, cols*ss) grid over ss x ss blocks -> (rows, cols) by mean or max."""
    nr, nc = fine.shape
    ss = supersample
    blocks = fine.reshape(nr // ss, ss, nc // ss, ss)
    if mode == "mean":
        return blocks.mean(axis=(1, 3))
    if mode == "max":
        return blocks.max(axis=(1, 3))
    raise ValueError(f"unknown block reduction {mode!r} (mean | max)")


def normalise(depth: np.ndarray, full_scale_depth: float) -> np.ndarray:
    """Depth (m) -> pressure in [0, 1], float32."""
    return np.clip(depth / full_scale_depth, 0.0, 1.0).astype(np.float32)


class TactileArray:
    """Turns the model's tactile sensordata into Myrmex images."""

    def __init__(self, model: mujoco.MjModel, site: str, rows: int, cols: int, pitch: float,
                 supersample: int, full_scale_depth: float, reduction: str = "mean") -> None:
        self.rows, self.cols, self.pitch = rows, cols, pitch
        self.supersample = supersample
        self.full_scale_depth = full_scale_depth
        self.reduction = reduction
        block_reduce(np.zeros((supersample, supersample)), supersample, reduction)  # check mode
        sensor = model.sensor(TACTILE_SENSOR)
        mesh = model.mesh(TACTILE_MESH).id
        nvert = int(model.mesh_vertnum[mesh])
        self.adr = int(sensor.adr[0])
        self.nvert = nvert
        self.xy = self.vertices_in_site(model, site)[:, :2]
        self.order = raster_order(self.xy, rows, cols, pitch, supersample)
        self._sel = self.adr + self.order  # sensordata index of each fine cell, raster order
        # The same indices grouped by taxel (rows*cols, ss*ss): one gather and one contiguous
        # reduction per image, ~5x faster than reshape-and-reduce over strided axes.
        ss = supersample
        self._sel_blocks = np.ascontiguousarray(
            self._sel.reshape(rows, ss, cols, ss).transpose(0, 2, 1, 3).reshape(rows * cols, -1))
        self._reduce = np.max if reduction == "max" else np.mean

    @classmethod
    def from_config(cls, model: mujoco.MjModel, site: str, tactile: dict) -> TactileArray:
        return cls(model, site, int(tactile["rows"]), int(tactile["cols"]),
                   float(tactile["pitch"]), int(tactile["supersample"]),
                   float(tactile["full_scale_depth"]), str(tactile.get("reduction", "mean")))

    @staticmethod
    def vertices_in_site(model: mujoco.MjModel, site: str) -> np.ndarray:
        """Plate vertices (N, 3) in the site frame (both frames are fixed on the pad body)."""
        mesh = model.mesh(TACTILE_MESH).id
        geom = model.geom(TACTILE_GEOM).id
        sid = model.site(site).id
        if model.geom_bodyid[geom] != model.site_bodyid[sid]:
            raise ValueError("tactile geom and sensor site must be on the same body")
        a, n = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        verts = model.mesh_vert[a:a + n].astype(float)
        rg = np.zeros(9)
        mujoco.mju_quat2Mat(rg, model.geom_quat[geom])
        body = model.geom_pos[geom] + verts @ rg.reshape(3, 3).T
        rs = np.zeros(9)
        mujoco.mju_quat2Mat(rs, model.site_quat[sid])
        return (body - model.site_pos[sid]) @ rs.reshape(3, 3)

    def fine_depth(self, sensordata: np.ndarray) -> np.ndarray:
        """Supersampled depth grid (m), raster order as documented above."""
        nr, nc = self.rows * self.supersample, self.cols * self.supersample
        return sensordata[self._sel].reshape(nr, nc)

    def depth(self, sensordata: np.ndarray) -> np.ndarray:
        """Depth per taxel (m), shape (rows, cols): block mean or max of the fine grid."""
        return block_reduce(self.fine_depth(sensordata), self.supersample, self.reduction)

    def image(self, sensordata: np.ndarray) -> np.ndarray:
        """Normalised pressure image, float32 (rows, cols) in [0, 1] (same as normalising
        depth(), on the hot path of every published image)."""
        taxel = self._reduce(sensordata[self._sel_blocks], axis=1)
        return normalise(taxel, self.full_scale_depth).reshape(self.rows, self.cols)
