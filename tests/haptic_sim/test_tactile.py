"""Tactile mapping (pure functions) and tactile images from real glances."""

from __future__ import annotations

import numpy as np
import pytest
from haptic_bringup.render import glance
from haptic_glance_controller.plain_loop import LoopResult
from haptic_sim.simulator import HapticSimulator
from haptic_sim.tactile import block_reduce, normalise, raster_order

P = 0.005


def grid_xy(rows: int, cols: int, ss: int) -> np.ndarray:
    """Cell-centre (x, y) of the documented order: col j -> -x, row i -> -y."""
    f = P / ss
    i, j = np.meshgrid(np.arange(rows * ss), np.arange(cols * ss), indexing="ij")
    x = (cols * ss / 2 - 0.5 - j) * f
    y = (rows * ss / 2 - 0.5 - i) * f
    return np.stack([x.ravel(), y.ravel()], axis=1)


def test_raster_order_recovers_shuffled_vertices() -> None:
    xy = grid_xy(4, 3, 2)
    perm = np.random.default_rng(0).permutation(len(xy))
    order = raster_order(xy[perm], 4, 3, P, 2)
    np.testing.assert_array_equal(perm[order], np.arange(len(xy)))
    with pytest.raises(ValueError):
        raster_order(xy[:-1], 4, 3, P, 2)
    with pytest.raises(ValueError):
        raster_order(xy + 0.4 * P / 2, 4, 3, P, 2)


def test_block_reduce_and_normalise() -> None:
    fine = np.arange(36, dtype=float).reshape(6, 6)
    np.testing.assert_allclose(block_reduce(fine, 3, "mean"), [[7, 10], [25, 28]])
    np.testing.assert_allclose(block_reduce(fine, 3, "max"), [[14, 17], [32, 35]])
    with pytest.raises(ValueError):
        block_reduce(fine, 3, "median")
    img = normalise(np.array([-1.0, 0.001, 0.004]), 0.002)
    assert img.dtype == np.float32
    np.testing.assert_allclose(img, [0.0, 0.5, 1.0])


def test_model_mapping_follows_documented_taxel_order(shared_sim: HapticSimulator) -> None:
    tac = shared_sim.tactile
    ss = tac.supersample
    xy = tac.xy[tac.order]  # vertex (x, y) of every fine cell in raster order
    np.testing.assert_allclose(xy, grid_xy(16, 16, ss), atol=1e-7)
    sd = np.zeros(shared_sim.model.nsensordata)
    sd[tac.adr + tac.order.reshape(16 * ss, 16 * ss)[0, -1]] = 0.002  # fine cell at +y, -x
    img = tac.image(sd)
    assert img.shape == (16, 16) and img[0, 15] == 1.0 and img.sum() == 1.0


@pytest.fixture(scope="module")
def glances(shared_sim: HapticSimulator) -> dict[str, LoopResult]:
    out = {}
    for key, obj, x, phi, dx, dy in [("cuboid_top", "cuboid", 0.0, 0.0, 0.0, 0.0),
                                     ("cuboid_edge", "cuboid", 0.5, 0.2 * np.pi, 0.0, 0.0),
                                     ("half_cylinder", "half_cylinder", 0.0, 0.0, 0.0, 0.0),
                                     ("cuboid_shift", "cuboid", 0.0, 0.0, 0.07, -0.06)]:
        shared_sim.reset()
        shared_sim.place_object(obj, "zone_1", dx=dx, dy=dy)
        out[key] = glance(shared_sim, "zone_1", x, phi)
    shared_sim.place_object(None, "zone_1")
    return out


def columns_with_signal(img: np.ndarray, frac: float = 0.3) -> np.ndarray:
    return np.nonzero(img.max(axis=0) >= frac * img.max())[0]


def test_cuboid_top_gives_a_full_image(glances: dict[str, LoopResult]) -> None:
    r = glances["cuboid_top"]
    assert r.result.outcome.name == "SUCCESS"
    assert (r.image >= 0.5 * r.image.max()).mean() > 0.95
    assert r.result.event_force < 5.0


def test_cuboid_edge_gives_a_line(glances: dict[str, LoopResult]) -> None:
    r = glances["cuboid_edge"]
    assert r.result.outcome.name == "SUCCESS" and r.result.event_force < 5.0
    cols = columns_with_signal(r.image)
    assert len(cols) <= 2 and abs(cols.mean() - 7.5) <= 1.0  # through the pad centre
    line = r.image[:, cols].max(axis=1)
    assert (line > 0.3 * r.image.max()).sum() >= 15  # continuous along the edge, no dots


def test_half_cylinder_gives_a_band(glances: dict[str, LoopResult]) -> None:
    r = glances["half_cylinder"]
    assert r.result.outcome.name == "SUCCESS" and r.result.event_force < 5.0
    cols = columns_with_signal(r.image, 0.1)
    assert 3 <= len(cols) <= 7 and abs(cols.mean() - 7.5) <= 1.0
    assert np.all(r.image[:, cols].max(axis=1) > 0.0)
    # Band, not a line: it fades away from the cylinder's top (curved, not flat).
    prof = r.image.max(axis=0)
    assert prof[cols].min() < 0.6 * prof.max()


def test_shifted_cuboid_shows_taxel_orientation(glances: dict[str, LoopResult]) -> None:
    """Cuboid moved +7 cm along zone x and -6 cm along zone y: only its corner is under the pad,
    which must show on the right columns (zone x ->) and the bottom rows (zone y up)."""
    img = glances["cuboid_shift"].image
    assert glances["cuboid_shift"].result.outcome.name == "SUCCESS"
    rows, cols = np.nonzero(img > 0.1 * img.max())
    assert cols.min() >= 8 and rows.min() >= 8
    assert img[15, 15] > 0 and img[0, 0] == 0


def test_fast_image_path_equals_depth_then_normalise() -> None:
    from haptic_sim.simulator import HapticSimulator
    from haptic_sim.tactile import normalise

    sim = HapticSimulator()
    tactile = sim.tactile
    data = np.random.default_rng(3).random(sim.model.nsensordata) * 0.003
    expected = normalise(tactile.depth(data), tactile.full_scale_depth)
    np.testing.assert_array_equal(tactile.image(data), expected)
