"""netft_driver as a ROS process against the emulated box run in this process: the published
wrench against the box's input (within a count), the calibration over HTTP or from parameters,
the watchdog on a silent box and its recovery, faults counted in diagnostics, the stop
request on shutdown, and a clear exit without a calibration."""

from __future__ import annotations

import itertools
import signal
import socket
import threading
import time
from collections.abc import Iterator

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from haptic_bringup.graph_spec import share_dir
from haptic_drivers.netft_driver_node import DEFAULTS, fetch_calibration
from haptic_emulators.netft_box import NetFtBox
from rclpy.qos import qos_profile_sensor_data

CONFIG = share_dir("haptic_drivers") / "config/netft_driver.yaml"
RATE = 250.0  # Hz: the box's stream in these tests
FAST = {"timeout": 0.3, "diagnostics_period": 0.2}


class BoxLoop:
    """The box ticked every 2 ms on wall time in a thread, as the emulator's world loop does."""

    def __init__(self, box: NetFtBox) -> None:
        self.box = box
        self.force, self.torque = (1.5, -2.25, 3.8), (0.01, -0.02, 0.003)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.002):
            self.box.tick(time.monotonic(), self.force, self.torque)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.box.close()


@pytest.fixture
def box_loop(request) -> Iterator[BoxLoop]:
    kw = getattr(request, "param", {})
    loop = BoxLoop(NetFtBox(rdt_port=0, http_port=0, rate=RATE, **kw))
    yield loop
    loop.close()


class Listener:
    def __init__(self, graph) -> None:
        self.graph = graph
        self.wrenches: list[WrenchStamped] = []
        self.diags: list[DiagnosticStatus] = []
        graph.node.create_subscription(WrenchStamped, "ft_sensor/wrench", self.wrenches.append,
                                       qos_profile_sensor_data)
        graph.node.create_subscription(DiagnosticArray, "diagnostics",
                                       lambda m: self.diags.extend(m.status), 10)

    def values(self, i: int = -1) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.diags[i].values}

    def wait_diag(self, check, what: str, timeout: float = 10.0) -> dict[str, str]:
        self.diags.clear()
        self.graph.spin_until(lambda: bool(self.diags) and check(self.diags[-1],
                                                                   self.values()),
                              timeout, what)
        return self.values()

    def wait_wrench(self, check, what: str, timeout: float = 10.0) -> WrenchStamped:
        self.wrenches.clear()
        self.graph.spin_until(lambda: bool(self.wrenches) and check(self.wrenches[-1]),
                              timeout, what)
        return self.wrenches[-1]


def start_driver(graph, box: NetFtBox, **parameters) -> None:
    graph.start("netft_driver", "haptic_drivers", "netft_driver", params=[CONFIG],
                parameters={"address": "127.0.0.1", "rdt_port": box.rdt_port,
                            "http_port": box.http_port or 1, **parameters})


def wrench_of(msg: WrenchStamped) -> tuple[tuple[float, ...], tuple[float, ...]]:
    f, t = msg.wrench.force, msg.wrench.torque
    return (f.x, f.y, f.z), (t.x, t.y, t.z)


def test_yaml_restates_the_defaults() -> None:
    cfg = yaml.safe_load(CONFIG.read_text())["netft_driver"]["ros__parameters"]
    assert cfg == DEFAULTS
    assert all(type(cfg[k]) is type(v) for k, v in DEFAULTS.items())


@pytest.mark.parametrize("box_loop", [{"force_unit": "lbf", "torque_unit": "N-mm",
                                       "counts_per_force": 100_000, "counts_per_torque": 2000}],
                         indirect=True)
def test_wrench_from_http_calibration_diagnostics_and_stop_on_shutdown(ros_graph,
                                                                       box_loop) -> None:
    box, cal = box_loop.box, box_loop.box.calibration
    listen = Listener(ros_graph)
    start_driver(ros_graph, box, **FAST)
    msg = listen.wait_wrench(lambda m: True, "a wrench on ft_sensor/wrench", 20)
    force, torque = wrench_of(msg)
    assert force == pytest.approx(box_loop.force, abs=cal.force_scale)  # within one count
    assert torque == pytest.approx(box_loop.torque, abs=cal.torque_scale)
    assert cal.force_scale == pytest.approx(4.4482216152605e-5)  # 1e5 counts per lbf
    assert msg.header.frame_id == "ft_sensor"
    assert abs(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 - time.time()) < 5.0

    box_loop.force = (0.0, 0.0, -10.0)
    msg = listen.wait_wrench(lambda m: m.wrench.force.z < -5, "the new wrench")
    assert wrench_of(msg)[0] == pytest.approx((0.0, 0.0, -10.0), abs=cal.force_scale)

    v = listen.wait_diag(lambda s, v: s.level == DiagnosticStatus.OK and int(v["received"]) > 100,
                         "diagnostics OK")
    assert v["calibration"] == f"http://127.0.0.1:{box.http_port}/netftapi2.xml"
    assert (v["lost"], v["out_of_order"], v["bad_size"], v["stale"]) == ("0", "0", "0", "false")
    assert v["counts_per_force"] == "100000 per lbf" and v["box_rate_hz"] == "250"
    assert 0.7 * RATE < float(v["rate_hz"]) < 1.3 * RATE, v["rate_hz"]
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in listen.wrenches]
    assert all(b >= a for a, b in itertools.pairwise(stamps))

    assert ros_graph.stop("netft_driver") == 0
    deadline = time.monotonic() + 2
    while box.status()["streaming"] and time.monotonic() < deadline:
        time.sleep(0.01)
    st = box.status()
    assert st["stops"] == 1 and not st["streaming"]


def test_silent_box_goes_stale_and_recovers_faults_are_counted(ros_graph, box_loop) -> None:
    box = box_loop.box
    listen = Listener(ros_graph)
    start_driver(ros_graph, box, **FAST)
    listen.wait_wrench(lambda m: True, "a wrench", 20)

    box.set_faults(silent=True)
    v = listen.wait_diag(lambda s, v: v["stale"] == "true", "diagnostics stale")
    assert listen.diags[-1].level == DiagnosticStatus.WARN
    assert "stale" in listen.diags[-1].message and int(v["restarts"]) == 1
    starts = box.status()["starts"]
    time.sleep(0.5)
    assert box.status()["starts"] > starts  # the driver keeps asking
    assert "stale; re-sending the start request" in ros_graph.log("netft_driver")

    box.set_faults(silent=False)
    v = listen.wait_diag(lambda s, v: s.level == DiagnosticStatus.OK, "diagnostics OK again")
    assert v["stale"] == "false"
    listen.wait_wrench(lambda m: True, "wrenches again")
    ros_graph.spin_until(lambda: "again" in ros_graph.log("netft_driver"), 5, "the recovery log")
    # records silenced after the last start request count as lost: compare the growth only
    v0 = listen.wait_diag(lambda s, v: v["stale"] == "false", "a diagnostic after the recovery")
    box0 = box.status()

    box.set_faults(loss=0.1, reorder=0.1)
    v = listen.wait_diag(lambda s, v: int(v["lost"]) > 5 and int(v["out_of_order"]) > 5,
                         "losses and late records counted")
    assert listen.diags[-1].level == DiagnosticStatus.WARN
    assert "lost" in listen.diags[-1].message and "late or duplicate" in listen.diags[-1].message
    box.set_faults(loss=0.0, reorder=0.0)
    v = listen.wait_diag(lambda s, v: s.level == DiagnosticStatus.OK, "OK after the faults")
    box_st = box.status()  # after the faults ended: a record the box was still deciding on
    # when they were switched off is in both counts
    lost, late = (int(v[k]) - int(v0[k]) for k in ("lost", "out_of_order"))
    dropped, reordered = (box_st[k] - box0[k] for k in ("dropped", "reordered"))
    assert 0.8 * dropped <= lost <= dropped and late <= reordered

    assert box.send_raw(b"\x00" * 35)
    v = listen.wait_diag(lambda s, v: v["bad_size"] == "1", "the short datagram counted")
    box.set_faults(status=0x40000000)
    v = listen.wait_diag(lambda s, v: s.level == DiagnosticStatus.ERROR, "the status word")
    assert v["last_status"] == "0x40000000" and int(v["status_errors"]) > 0
    assert "box status 0x40000000" in listen.diags[-1].message


@pytest.mark.parametrize("box_loop", [{"http": False, "counts_per_force": 1000,
                                       "counts_per_torque": 1_000_000}], indirect=True)
def test_override_without_http_unanswered_start_then_recovery_and_sigterm(ros_graph,
                                                                          box_loop) -> None:
    box = box_loop.box
    box.set_faults(ignore_start=True)
    listen = Listener(ros_graph)
    start_driver(ros_graph, box, counts_per_force=1000.0, counts_per_torque=1_000_000.0,
                 start_retries=3, start_period=0.05, **FAST)
    listen.wait_diag(lambda s, v: s.level == DiagnosticStatus.ERROR, "diagnostics ERROR", 20)
    assert "no record after" in listen.diags[-1].message
    assert "no RDT record from 127.0.0.1" in ros_graph.log("netft_driver")
    assert listen.values()["calibration"] == "parameters"

    box.set_faults(ignore_start=False)  # the slow retries (1 s) pick the box up
    msg = listen.wait_wrench(lambda m: True, "a wrench after the box answered")
    assert wrench_of(msg)[0] == pytest.approx(box_loop.force, abs=1e-3)
    listen.wait_diag(lambda s, v: s.level == DiagnosticStatus.OK, "diagnostics OK")

    proc = ros_graph.procs["netft_driver"]
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=10) == 0
    deadline = time.monotonic() + 2
    while box.status()["streaming"] and time.monotonic() < deadline:
        time.sleep(0.01)
    assert box.status()["stops"] == 1


def test_a_box_that_answers_late_is_asked_again() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    boxes: list[NetFtBox] = []
    late = threading.Timer(1.0, lambda: boxes.append(
        NetFtBox(rdt_port=0, http_port=port, counts_per_force=123_000)))
    late.start()
    try:
        t0 = time.monotonic()
        cal, url = fetch_calibration("127.0.0.1", port, 10.0)
        assert 0.9 < time.monotonic() - t0 < 5.0
        assert cal.counts_per_force == 123_000 and url.endswith(f":{port}/netftapi2.xml")
    finally:
        late.join()
        for b in boxes:
            b.close()


def test_no_calibration_is_a_clear_error(ros_graph) -> None:
    with socket.socket() as s:  # a TCP port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = ros_graph.start("netft_driver", "haptic_drivers", "netft_driver", params=[CONFIG],
                           parameters={"address": "127.0.0.1", "http_port": port,
                                       "http_timeout": 1.0})
    assert proc.wait(timeout=20) == 2
    log = ros_graph.log("netft_driver")
    assert f"cannot read the calibration from http://127.0.0.1:{port}/netftapi2.xml" in log
    assert "counts_per_force and counts_per_torque" in log
    ros_graph.procs.pop("netft_driver").log_file.close()
