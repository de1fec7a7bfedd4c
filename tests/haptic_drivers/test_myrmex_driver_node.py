"""myrmex_driver as a ROS process against the emulated Myrmex on a pty (ticked in this process).

The driver's `device` is a symlink in tmp_path, as a udev rule's /dev/myrmex02 would be: a
module that is unplugged and plugged in again comes back as another tty behind the same name
(a new MyrmexDevice is a new pty, and the link is re-pointed).
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from haptic_bringup.graph_spec import share_dir
from haptic_common.messages import msg_to_image
from haptic_drivers.myrmex_driver_node import DEFAULTS
from haptic_emulators.myrmex_device import MyrmexDevice
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image

CONFIG = share_dir("haptic_drivers") / "config/myrmex_driver.yaml"
ADAPTERS = share_dir("haptic_drivers") / "config/adapters.yaml"
IMAGE = np.random.default_rng(11).random((16, 16)).astype(np.float64)
IMAGE[2, 13] = 1.0
RAW = np.rint((1.0 - IMAGE) * 4095).astype(np.uint16)


class TickedDevice:
    """The emulated module, ticked every 2 ms by a thread as the emulator's loop would; the
    device behind it can be swapped (unplugged, plugged in again)."""

    def __init__(self, link: Path, **kwargs) -> None:
        self.link = link
        self.lock = threading.Lock()
        self.dev: MyrmexDevice | None = None
        self.plug(**kwargs)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def plug(self, **kwargs) -> None:
        dev = MyrmexDevice(**kwargs)
        tmp = self.link.with_name(self.link.name + ".new")
        os.symlink(dev.path, tmp)
        os.replace(tmp, self.link)
        with self.lock:
            self.dev = dev

    def unplug(self) -> None:
        with self.lock:
            if self.dev is not None:
                self.dev.close()
            self.dev = None

    def _run(self) -> None:
        while not self._stop.is_set():
            with self.lock:
                if self.dev is not None:
                    self.dev.tick(time.monotonic(), IMAGE)
            time.sleep(0.002)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.unplug()


@pytest.fixture
def module(tmp_path: Path) -> Iterator[TickedDevice]:
    ticked = TickedDevice(tmp_path / "myrmex02", frame_rate=125.0, streaming=True)
    yield ticked
    ticked.close()


def diag_values(msg: DiagnosticArray) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.status[0].values}


def start_driver(ros_graph, module: TickedDevice, **params) -> tuple[list, list]:
    ros_graph.start("myrmex_driver", "haptic_drivers", "myrmex_driver", params=[CONFIG],
                    parameters={"device": str(module.link), "timeout": 0.3,
                                "retry_period": 0.2, **params})
    raw: list[Image] = []
    diags: list[DiagnosticArray] = []
    ros_graph.node.create_subscription(Image, "myrmex/raw", raw.append, qos_profile_sensor_data)
    ros_graph.node.create_subscription(DiagnosticArray, "diagnostics", diags.append, 10)
    return raw, diags


def raw_counts(msg: Image) -> np.ndarray:
    assert (msg.encoding, msg.height, msg.width, msg.step, msg.is_bigendian) == \
        ("mono16", 16, 16, 32, 0)
    return np.frombuffer(bytes(msg.data), "<u2").reshape(16, 16)


def test_config_yaml_restates_the_defaults() -> None:
    params = yaml.safe_load(CONFIG.read_text())["myrmex_driver"]["ros__parameters"]
    assert params == DEFAULTS
    assert all(type(params[k]) is type(v) for k, v in DEFAULTS.items())


def test_already_streaming_module_through_the_adapter_with_checksum_faults(
        ros_graph, module) -> None:
    time.sleep(0.3)  # streaming into a pty nobody reads: the driver opens mid-stream
    raw, diags = start_driver(ros_graph, module)
    ros_graph.start("myrmex_adapter", "haptic_drivers", "myrmex_adapter", params=[ADAPTERS])
    tactile: list[Image] = []
    ros_graph.node.create_subscription(Image, "tactile/image", tactile.append,
                                       qos_profile_sensor_data)
    ros_graph.spin_until(lambda: len(tactile) >= 5 and len(raw) >= 5, 30,
                         "myrmex/raw and tactile/image")
    assert np.array_equal(raw_counts(raw[-1]), RAW)
    assert raw[-1].header.frame_id == "myrmex_sensor"
    assert msg_to_image(tactile[-1]) == pytest.approx(IMAGE, abs=0.5 / 4095 + 1e-6)
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in raw]
    assert np.all(np.diff(stamps) > 0)
    assert abs(stamps[-1] * 1e-9 - time.time()) < 5.0  # the node's (wall) clock
    assert module.dev.status()["frame_rate"] == pytest.approx(125.0)  # period_us 8000 sent

    ros_graph.spin_until(lambda: diags and diags[-1].status[0].level == b"\x00", 10,
                         "diagnostics OK")
    n = len(raw)
    t0 = time.monotonic()
    ros_graph.spin_until(lambda: len(raw) >= n + 100 or time.monotonic() - t0 > 1.2, 5, "rate")
    assert (len(raw) - n) / (time.monotonic() - t0) > 80  # ~125 Hz (best effort, loaded host)

    with module.lock:
        module.dev.set_faults(checksum_error=0.3)
    ros_graph.spin_until(
        lambda: diags and int(diag_values(diags[-1])["checksum_errors"]) >= 10, 10,
        "checksum errors in diagnostics")
    assert any(d.status[0].level == b"\x01" and "checksum" in d.status[0].message
               for d in diags[-3:])
    with module.lock:
        corrupted = module.dev.status()["frames_corrupted"]
        module.dev.set_faults(checksum_error=0.0)
    n = len(raw)
    ros_graph.spin_until(lambda: len(raw) >= n + 50, 10, "frames after the fault")
    assert all(np.array_equal(raw_counts(m), RAW) for m in raw[n:])  # no corrupted frame out
    ros_graph.spin_until(lambda: diags[-1].status[0].level == b"\x00", 10, "OK again")
    assert int(diag_values(diags[-1])["checksum_errors"]) >= corrupted


def test_silence_warns_and_restarts_then_a_vanished_module_reconnects(ros_graph, module) -> None:
    raw, diags = start_driver(ros_graph, module)
    ros_graph.spin_until(lambda: len(raw) >= 10, 30, "myrmex/raw")

    with module.lock:  # the module stops talking (port still open)
        module.dev.set_faults(silent=True)
    ros_graph.spin_until(lambda: diags and "no frame" in diags[-1].status[0].message, 10,
                         "diagnostics WARN on silence")
    assert diags[-1].status[0].level == b"\x01"
    ros_graph.spin_until(lambda: int(diag_values(diags[-1])["restarts"]) >= 1, 10, "a restart")
    with module.lock:
        module.dev.set_faults(silent=False)
    n = len(raw)
    ros_graph.spin_until(lambda: len(raw) >= n + 10, 10, "frames after the silence")

    module.unplug()  # the pty disappears, as an unplugged USB module
    ros_graph.spin_until(lambda: "lost" in ros_graph.log("myrmex_driver"), 10, "the loss logged")
    ros_graph.spin_until(lambda: diags[-1].status[0].level == b"\x02", 10, "diagnostics ERROR")
    time.sleep(0.5)  # a few failed reopens
    module.plug(frame_rate=125.0)  # plugged in again: a new tty behind the same link
    n = len(raw)
    ros_graph.spin_until(lambda: len(raw) >= n + 20, 20, "frames after the reconnect")
    assert np.array_equal(raw_counts(raw[-1]), RAW)
    ros_graph.spin_until(lambda: diag_values(diags[-1])["reconnects"] == "1"
                         and diags[-1].status[0].level == b"\x00", 10, "reconnects 1, OK")
    log = ros_graph.log("myrmex_driver")
    assert "cannot open" in log and "(reconnect 1)" in log

    assert ros_graph.stop("myrmex_driver") == 0
    time.sleep(0.1)
    with module.lock:
        assert module.dev.status()["streaming"] is False  # stop sent on shutdown


@pytest.mark.parametrize(
    ("params", "match"),
    [({"period_us": 8050}, "period_us must be a multiple of 100"),
     ({"lut": "/nonexistent/lut.txt"}, "lut must be 'identity' or a file"),
     ({"device_id": 0}, "device_id must be in 1..201")],
)
def test_bad_parameters_end_with_a_clear_error(ros_graph, params, match) -> None:
    proc = ros_graph.start("myrmex_driver", "haptic_drivers", "myrmex_driver", params=[CONFIG],
                           parameters=params)
    assert proc.wait(timeout=30) == 2
    assert match in ros_graph.log("myrmex_driver")
