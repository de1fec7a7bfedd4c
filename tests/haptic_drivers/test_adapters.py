"""Sensor adapters: the plain cores with recorded-looking raw data, then each node as a process."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import WrenchStamped
from haptic_bringup.graph_spec import share_dir
from haptic_common.messages import msg_to_image
from haptic_drivers.ft_adapter import DEFAULTS as FT_DEFAULTS
from haptic_drivers.ft_adapter import FtAdapter, FtParams
from haptic_drivers.myrmex_adapter import DEFAULTS as MYRMEX_DEFAULTS
from haptic_drivers.myrmex_adapter import MyrmexAdapter, MyrmexParams
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger

CONFIG = share_dir("haptic_drivers") / "config/adapters.yaml"
BAND_RAW = 2000  # counts: a firm press (pressure 1 - 2000/4095 = 0.5116)
BAND_P = 1.0 - BAND_RAW / 4095


def band_frame(rows: slice = slice(5, 8), seed: int = 0) -> np.ndarray:
    """A raw frame as the Myrmex sends it: unloaded (4095 minus a few counts of noise) except
    a 3 x 16 band of device rows pressed to ~2000 counts; flat, row-major, uint16."""
    rng = np.random.default_rng(seed)
    frame = 4095 - rng.integers(0, 4, size=(16, 16))
    frame[rows] = BAND_RAW + rng.integers(-3, 4, size=frame[rows].shape)
    return frame.astype(np.uint16).ravel()


def pressed(image: np.ndarray) -> np.ndarray:
    return image > 0.25


# ------------------------------------------------------------------------------ Myrmex core
def test_myrmex_band_lands_in_the_device_rows_without_rotation() -> None:
    image = MyrmexAdapter().convert(band_frame())
    assert image.shape == (16, 16) and image.dtype == np.float32
    assert np.array_equal(np.flatnonzero(pressed(image).all(axis=1)), [5, 6, 7])
    assert not pressed(image)[[r for r in range(16) if r not in (5, 6, 7)]].any()
    assert image[5:8] == pytest.approx(BAND_P, abs=1e-3)
    assert image[:5].max() < 1e-3 and image.min() >= 0.0


@pytest.mark.parametrize(
    ("params", "axis", "where"),
    [
        ({"rotate": 90}, "cols", [5, 6, 7]),       # new[i, j] = old[j, 15 - i]
        ({"rotate": 180}, "rows", [8, 9, 10]),
        ({"rotate": 270}, "cols", [8, 9, 10]),
        ({"flip_rows": True}, "rows", [8, 9, 10]),
        ({"flip_cols": True}, "rows", [5, 6, 7]),  # a row band is symmetric under column flips
        ({"rotate": 90, "flip_cols": True}, "cols", [8, 9, 10]),
        ({"rotate": 180, "flip_rows": True}, "rows", [5, 6, 7]),
    ],
)
def test_myrmex_band_after_rotation_and_flips(params, axis, where) -> None:
    image = MyrmexAdapter(MyrmexParams.from_dict(params)).convert(band_frame())
    lines = pressed(image).all(axis=1 if axis == "rows" else 0)
    assert np.array_equal(np.flatnonzero(lines), where)
    assert pressed(image).sum() == 3 * 16


def test_myrmex_rotation_is_counter_clockwise_and_flips_follow_it() -> None:
    raw = np.full((16, 16), 4095)
    raw[0, 15] = 0  # the device's top-right taxel, fully pressed

    def peak(**kw) -> tuple[int, int]:
        img = MyrmexAdapter(MyrmexParams(**kw)).convert(raw)
        return tuple(int(v) for v in np.argwhere(img == 1.0)[0])

    assert peak() == (0, 15)
    assert peak(rotate=90) == (0, 0)
    assert peak(rotate=180) == (15, 0)
    assert peak(rotate=270) == (15, 15)
    assert peak(rotate=90, flip_rows=True) == (15, 0)  # flips after rotating
    assert peak(flip_rows=True, flip_cols=True) == (15, 0)


def test_myrmex_inversion_and_zero_threshold() -> None:
    zeros = np.zeros(256, dtype=np.uint16)
    assert np.all(MyrmexAdapter().convert(zeros) == 1.0)
    assert np.all(MyrmexAdapter(MyrmexParams(inverted=False)).convert(zeros) == 0.0)
    assert np.all(MyrmexAdapter().convert(np.full(256, 4095)) == 0.0)
    noisy = band_frame()
    noisy[:16] = 4095 - 40  # one row of 1 % noise
    plain = MyrmexAdapter().convert(noisy)
    assert plain[0] == pytest.approx(40 / 4095)
    clean = MyrmexAdapter(MyrmexParams(zero_threshold=0.02)).convert(noisy)
    assert np.all(clean[0] == 0.0) and np.array_equal(clean[5:8], plain[5:8])
    assert MyrmexAdapter().convert(noisy.reshape(16, 16)) == pytest.approx(plain)


@pytest.mark.parametrize(
    ("raw", "match"),
    [
        (np.full(255, 4095), "256 values"),
        (np.full((8, 32), 4095), "256 values"),
        (np.r_[np.full(255, 4095), 4096], "outside"),
        (np.r_[np.full(255, 4095.0), -1.0], "outside"),
        (np.r_[np.full(255, 4095.0), np.nan], "non-finite"),
        (np.r_[np.full(255, 4095.0), np.inf], "non-finite"),
        (np.array(["4095"] * 256), "numeric"),
    ],
)
def test_myrmex_bad_frames_raise_and_produce_nothing(raw, match) -> None:
    adapter = MyrmexAdapter()
    before = adapter.params
    with pytest.raises(ValueError, match=match):
        adapter.convert(raw)
    assert adapter.params == before
    assert np.array_equal(adapter.convert(band_frame()), MyrmexAdapter().convert(band_frame()))


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"rotate": 45}, "rotate"),
        ({"rotate": -90}, "rotate"),
        ({"rows": 0}, "rows"),
        ({"full_scale": 4095.5}, "full_scale"),
        ({"inverted": 1}, "inverted"),
        ({"zero_threshold": 1.0}, "zero_threshold"),
        ({"zero_threshold": -0.1}, "zero_threshold"),
        ({"rotation": 90}, "unknown"),
    ],
)
def test_myrmex_params_are_validated(params, match) -> None:
    with pytest.raises(ValueError, match=match):
        MyrmexParams.from_dict(params)


def test_myrmex_params_frozen_and_defaults() -> None:
    p = MyrmexParams.from_dict(MYRMEX_DEFAULTS)
    assert p == MyrmexParams() and p.image_shape == (16, 16)
    with pytest.raises(AttributeError):
        p.rotate = 90  # type: ignore[misc]
    assert MyrmexParams(rows=8, rotate=90).image_shape == (16, 8)


# ------------------------------------------------------------------------------ F/T core
RATE = 125.0  # Hz, the ATI driver's rate in the stack
FREE = (np.array([0.8, -1.2, -14.7]), np.array([0.05, 0.11, -0.002]))  # tool weight + offsets


def test_ft_passthrough_by_default() -> None:
    ft = FtAdapter()
    for k in range(5):
        r = ft.update(*FREE, k / RATE)
        assert np.array_equal(r.force, FREE[0]) and np.array_equal(r.torque, FREE[1])
        assert r.t == k / RATE
    assert [np.all(b == 0) for b in ft.bias] == [True, True] and not ft.taring


def test_ft_low_pass_step_reaches_63_percent_after_one_time_constant() -> None:
    fc = 5.0
    tau = 1.0 / (2 * math.pi * fc)
    ft = FtAdapter(FtParams(cutoff_hz=fc))
    ft.update(np.zeros(3), np.zeros(3), 0.0)
    rng = np.random.default_rng(1)
    t, out = 0.0, None
    step_f, step_t = np.array([0.0, 0.0, 10.0]), np.array([0.0, 1.0, 0.0])
    while t < tau - 1e-12:  # irregular driver timing: 6-10 ms
        t = min(t + rng.uniform(0.006, 0.010), tau)
        out = ft.update(step_f, step_t, t)
    assert out is not None and out.t == pytest.approx(tau)
    assert out.force[2] == pytest.approx(10.0 * (1 - math.exp(-1)), rel=1e-9)
    assert out.torque[1] == pytest.approx(1 - math.exp(-1), rel=1e-9)
    assert out.force[:2] == pytest.approx([0.0, 0.0])
    for _ in range(200):
        t += 1 / RATE
        out = ft.update(step_f, step_t, t)
    assert out.force[2] == pytest.approx(10.0, rel=1e-6)


def test_ft_tare_subtracts_the_mean_of_the_tare_window() -> None:
    rng = np.random.default_rng(2)
    ft = FtAdapter()
    readings = [(FREE[0] + rng.normal(0, 0.05, 3), FREE[1] + rng.normal(0, 0.002, 3))
                for _ in range(20)]
    ft.update(*readings[0], 0.0)
    ft.tare(10)
    assert ft.taring
    for k, r in enumerate(readings[1:11], start=1):
        out = ft.update(*r, k / RATE)
        if k < 10:  # still the old (no) bias during the window
            assert np.array_equal(out.force, r[0])
    assert not ft.taring
    mean_f = np.mean([r[0] for r in readings[1:11]], axis=0)
    mean_t = np.mean([r[1] for r in readings[1:11]], axis=0)
    assert ft.bias[0] == pytest.approx(mean_f) and ft.bias[1] == pytest.approx(mean_t)
    assert out.force == pytest.approx(readings[10][0] - mean_f)  # applied from the last one
    contact = ft.update(FREE[0] + np.array([0, 0, 5.0]), FREE[1], 11 / RATE)
    assert contact.force == pytest.approx(FREE[0] + np.array([0, 0, 5.0]) - mean_f)
    ft.clear_bias()
    assert np.array_equal(ft.update(*FREE, 12 / RATE).force, FREE[0])


def test_ft_tare_with_filter_drops_the_bias_at_once() -> None:
    ft = FtAdapter(FtParams(cutoff_hz=2.0))
    for k in range(300):
        ft.update(*FREE, k / RATE)
    ft.tare(5)
    for k in range(300, 305):
        out = ft.update(*FREE, k / RATE)
    assert out.force == pytest.approx(np.zeros(3), abs=1e-9)


def test_ft_sign_flip() -> None:
    ft = FtAdapter(FtParams.from_dict({"sign": -1}))
    out = ft.update(*FREE, 0.0)
    assert np.array_equal(out.force, -FREE[0]) and np.array_equal(out.torque, -FREE[1])
    ft.tare(1)
    ft.update(*FREE, 0.008)
    assert ft.bias[0] == pytest.approx(-FREE[0])


def test_ft_time_going_back_resets_the_filter() -> None:
    ft = FtAdapter(FtParams(cutoff_hz=1.0))
    ft.update(np.zeros(3), np.zeros(3), 100.0)
    lagged = ft.update(np.ones(3), np.ones(3), 100.008)
    assert 0.0 < lagged.force[0] < 0.1
    restarted = ft.update(np.ones(3), np.ones(3), 0.5)  # driver restarted its clock
    assert np.array_equal(restarted.force, np.ones(3)) and ft.filter_resets == 1
    same_time = ft.update(np.zeros(3), np.zeros(3), 0.5)  # dt = 0: output held
    assert np.array_equal(same_time.force, np.ones(3))


@pytest.mark.parametrize(
    ("force", "torque", "t", "match"),
    [
        ([0.0, np.nan, 0.0], [0.0, 0.0, 0.0], 1.0, "force must be finite"),
        ([0.0, 0.0, 0.0], [np.inf, 0.0, 0.0], 1.0, "torque must be finite"),
        ([0.0, 0.0], [0.0, 0.0, 0.0], 1.0, "shape"),
        ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], math.nan, "time"),
    ],
)
def test_ft_bad_readings_raise_and_change_nothing(force, torque, t, match) -> None:
    ft = FtAdapter(FtParams(cutoff_hz=3.0))
    ft.update(*FREE, 0.0)
    ft.tare(2)
    ft.update(*FREE, 0.008)
    with pytest.raises(ValueError, match=match):
        ft.update(force, torque, t)
    assert ft.taring and ft.last_time == 0.008
    out = ft.update(*FREE, 0.016)  # completes the tare with the two good readings only
    assert not ft.taring and out.force == pytest.approx(np.zeros(3))


@pytest.mark.parametrize(
    ("params", "match"),
    [({"sign": 0}, "sign"), ({"sign": True}, "sign"), ({"cutoff_hz": -1.0}, "cutoff_hz"),
     ({"cutoff_hz": math.inf}, "cutoff_hz"), ({"bias": 1.0}, "unknown")],
)
def test_ft_params_are_validated(params, match) -> None:
    with pytest.raises(ValueError, match=match):
        FtParams.from_dict(params)
    assert FtParams.from_dict(FT_DEFAULTS) == FtParams()
    with pytest.raises(ValueError, match="positive"):
        FtAdapter().tare(0)


# ------------------------------------------------------------------------------ config
def test_adapters_yaml_restates_the_code_defaults() -> None:
    cfg = yaml.safe_load(CONFIG.read_text())
    assert cfg["myrmex_adapter"]["ros__parameters"] == {**MYRMEX_DEFAULTS,
                                                        "tactile_frame": "myrmex_sensor"}
    assert cfg["ft_adapter"]["ros__parameters"] == {**FT_DEFAULTS, "tare_samples": 50,
                                                    "ft_frame": "ft_sensor"}
    for node in cfg.values():  # same ROS types as the declared defaults
        for key, value in node["ros__parameters"].items():
            default = {**MYRMEX_DEFAULTS, **FT_DEFAULTS}.get(key, value)
            assert type(value) is type(default), key


# ------------------------------------------------------------------------------ nodes
def test_myrmex_adapter_node(ros_graph) -> None:
    ros_graph.start("myrmex_adapter", "haptic_drivers", "myrmex_adapter", params=[CONFIG])
    node = ros_graph.node
    got: list[Image] = []
    node.create_subscription(Image, "tactile/image", got.append, qos_profile_sensor_data)
    pub = node.create_publisher(Image, "myrmex/raw", qos_profile_sensor_data)
    frame = band_frame()
    raw = Image(height=16, width=16, encoding="mono16", is_bigendian=0, step=32,
                data=frame.astype("<u2").tobytes())
    raw.header.stamp.sec, raw.header.stamp.nanosec = 1_726_000_000, 123_456_789
    raw.header.frame_id = "myrmex_device"
    bad = Image(height=16, width=16, encoding="mono8", step=16, data=bytes(256))

    def publish_until_output() -> bool:
        pub.publish(bad)  # dropped with a logged error, never published
        pub.publish(raw)
        return bool(got)

    ros_graph.spin_until(publish_until_output, 20, "an image on tactile/image")
    ros_graph.spin_until(lambda: "dropped a frame" in ros_graph.log("myrmex_adapter"), 10,
                         "the error for the mono8 frame")
    out = got[-1]
    assert out.encoding == "32FC1" and out.header.frame_id == "myrmex_sensor"
    assert (out.header.stamp.sec, out.header.stamp.nanosec) == (1_726_000_000, 123_456_789)
    image = msg_to_image(out)
    assert np.array_equal(image, MyrmexAdapter().convert(frame))
    assert image[5:8] == pytest.approx(BAND_P, abs=1e-3) and image[:5].max() < 1e-3
    assert all(msg_to_image(m).shape == (16, 16) for m in got)  # only the good frames came out


def test_ft_adapter_node_tare(ros_graph) -> None:
    ros_graph.start("ft_adapter", "haptic_drivers", "ft_adapter", params=[CONFIG])
    node = ros_graph.node
    got: list[WrenchStamped] = []
    node.create_subscription(WrenchStamped, "ft_sensor/wrench", got.append,
                             qos_profile_sensor_data)
    pub = node.create_publisher(WrenchStamped, "ft_sensor/raw", qos_profile_sensor_data)
    tare = ros_graph.client(Trigger, "ft_sensor/tare")
    early = ros_graph.call(tare, Trigger.Request())
    assert not early.success and "no reading" in early.message

    sent = {"n": 0}
    force, torque = FREE

    def publish(f: np.ndarray) -> None:
        msg = WrenchStamped()
        msg.header.frame_id = "ati_raw"
        msg.header.stamp.sec, msg.header.stamp.nanosec = 1_726_000_000 + sent["n"], 5_000_000
        msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = f.tolist()
        msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = torque.tolist()
        pub.publish(msg)
        sent["n"] += 1

    def latest() -> tuple[np.ndarray, np.ndarray]:
        w = got[-1].wrench
        return (np.array([w.force.x, w.force.y, w.force.z]),
                np.array([w.torque.x, w.torque.y, w.torque.z]))

    def streamed(f: np.ndarray, check) -> bool:
        publish(f)
        return bool(got) and check()

    ros_graph.spin_until(lambda: streamed(force, lambda: True), 20, "a wrench on ft_sensor/wrench")
    assert latest()[0] == pytest.approx(force) and latest()[1] == pytest.approx(torque)
    out = got[-1]
    assert out.header.frame_id == "ft_sensor" and out.header.stamp.nanosec == 5_000_000
    assert 1_726_000_000 <= out.header.stamp.sec < 1_726_000_000 + sent["n"]

    res = ros_graph.call(tare, Trigger.Request())
    assert res.success and "50 readings" in res.message, res.message
    ros_graph.spin_until(lambda: streamed(force, lambda: abs(latest()[0]).max() < 1e-9), 30,
                         "the bias removed after the tare")
    assert latest()[1] == pytest.approx(np.zeros(3), abs=1e-12)
    push = force + np.array([0.0, 0.0, 4.0])
    ros_graph.spin_until(lambda: streamed(push, lambda: latest()[0][2] > 1.0), 20,
                         "a contact force after the tare")
    assert latest()[0] == pytest.approx([0.0, 0.0, 4.0], abs=1e-9)
    assert "tared: bias force" in ros_graph.log("ft_adapter")
