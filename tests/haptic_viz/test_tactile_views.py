"""tactile_views: the grey image and the cubes follow the contract's taxel order on the pad the
MJCF describes (no ROS)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from haptic_description.robot import default_robot
from haptic_viz.tactile_views import (
    PadGeometry,
    check_image,
    cube_list,
    pressure_colours,
    taxel_centres,
    to_mono8,
)

PAD = PadGeometry.from_description()


def test_the_pad_is_the_mjcf_sensing_face() -> None:
    robot = default_robot()
    model = mujoco.MjModel.from_xml_path(str(robot.description_file()))
    pad = model.geom("myrmex_pad")
    assert (PAD.size_x, PAD.size_y) == pytest.approx(tuple(2 * pad.size[:2]))
    assert PAD.size_x == pytest.approx(0.08)


def test_taxel_centres_follow_the_contract() -> None:
    xy = taxel_centres(16, 16, PAD)
    # image[i, j] is the taxel at x = (7.5 - j) * 5 mm, y = (7.5 - i) * 5 mm
    assert xy[0, 0] == pytest.approx((0.0375, 0.0375))
    assert xy[15, 15] == pytest.approx((-0.0375, -0.0375))
    assert xy[2, 5] == pytest.approx(((7.5 - 5) * 0.005, (7.5 - 2) * 0.005))


def test_mono8_scales_and_enlarges_by_nearest_neighbour() -> None:
    img = np.zeros((16, 16))
    img[0, 1], img[3, 2] = 1.0, 0.5
    grey = to_mono8(img, 8)
    assert grey.shape == (128, 128) and grey.dtype == np.uint8
    assert grey[0:8, 8:16].min() == 255 and grey[24:32, 16:24].min() == 128
    assert int(grey.sum()) == 64 * (255 + 128)
    np.testing.assert_array_equal(to_mono8(img, 1), np.rint(img * 255))
    with pytest.raises(ValueError, match="upscale"):
        to_mono8(img, 0)


def test_cubes_stand_out_of_the_face_by_pressure() -> None:
    img = np.zeros((16, 16))
    img[4, 9] = 1.0
    cubes = cube_list(img, PAD, max_height=0.02)
    assert cubes.points.shape == (256, 3) and cubes.colours.shape == (256, 4)
    k = 4 * 16 + 9
    assert cubes.points[k, :2] == pytest.approx(taxel_centres(16, 16, PAD)[4, 9])
    assert cubes.points[k, 2] - cubes.points[0, 2] == pytest.approx(0.02)
    assert np.ptp(np.delete(cubes.points[:, 2], k)) == 0.0
    assert cubes.scale[0] < 0.005 and cubes.scale[1] < 0.005  # gaps between taxels
    np.testing.assert_allclose(cubes.colours[k], [1, 1, 1, 1])
    np.testing.assert_allclose(pressure_colours(np.array([0.0, 0.5])),
                               [[0, 0, 0, 1], [1, 0.5, 0, 1]])


@pytest.mark.parametrize(("image", "match"), [
    (np.zeros((8, 8)), "16x16"),
    (np.full((16, 16), np.nan), "non-finite"),
    (np.full((16, 16), 1.5), r"\[0, 1\]"),
    (np.full((16, 16), -0.1), r"\[0, 1\]"),
])
def test_bad_images_are_refused(image, match) -> None:
    with pytest.raises(ValueError, match=match):
        check_image(image, 16, 16)
