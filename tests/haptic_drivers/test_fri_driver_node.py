"""The real `fri_driver` executable (the arm-driver shell over FriBackend) against a fake KRC
on 127.0.0.1: joint_states with robot.yaml's names, a JointImpedanceCommand reaching the wire
in command mode, driver/info's FRI status, the stop request when the node stops. And the
config file restating the parameters' defaults."""

from __future__ import annotations

import itertools
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from haptic_description.robot import default_robot
from haptic_drivers import fri_packets as fp
from haptic_drivers.fri_driver_node import DEFAULTS
from haptic_msgs.msg import JointImpedanceCommand
from haptic_msgs.srv import GetDriverInfo
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState

CONFIG = (Path(__file__).resolve().parents[2] / "ros_ws/src/haptic_drivers/config"
          / "fri_driver.yaml")
M_DIAG = np.array([1.2, 1.5, 0.5, 0.55, 0.1, 0.08, 0.05])
SETPOINT = np.array(default_robot().home, np.float32)
MEASURED = SETPOINT + np.float32(0.002)


def test_the_config_file_restates_the_defaults() -> None:
    params = yaml.safe_load(CONFIG.read_text())["fri_driver"]["ros__parameters"]
    assert params == DEFAULTS
    assert DEFAULTS["cycle_time"] == default_robot().robot["cycle_time"]


class KrcThread(threading.Thread):
    """A KRC sending a measurement every 8 ms and keeping every answer."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.008)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.state, self.ack = fp.STATE_MON, fp.KRL_ACK_OPENED
        self.answers: list[np.void] = []
        self.stop = threading.Event()

    def run(self) -> None:
        seq = 0
        while not self.stop.is_set():
            seq = (seq + 1) & 0xFFFF
            ints = np.zeros(16, np.int32)
            ints[fp.KRL_ACK_INDEX] = self.ack
            self.sock.sendto(fp.encode_measurement(
                sendSeqCount=seq, state=self.state, quality=fp.PERFECT, control=fp.JNT_IMP,
                power=0x7F, intData=ints, msrJntPos=MEASURED, cmdJntPos=SETPOINT,
                massMatrix=np.diag(M_DIAG).reshape(-1), timestamp=seq * 0.008,
                desiredMsrSampleTime=0.008), ("127.0.0.1", self.port))
            t_end = time.monotonic() + 0.008
            while (left := t_end - time.monotonic()) > 0:
                self.sock.settimeout(left)
                try:
                    self.answers.append(fp.decode_command(self.sock.recv(2048)))
                except (TimeoutError, BlockingIOError):
                    break


@pytest.fixture
def krc():
    k = KrcThread()
    k.start()
    yield k
    k.stop.set()
    k.join(2)
    k.sock.close()


def test_the_driver_on_a_fake_krc(ros_graph, krc) -> None:
    g = ros_graph
    g.start("fri_driver", "haptic_drivers", "fri_driver", params=[CONFIG],
            parameters={"address": "127.0.0.1", "port": krc.port})
    states: list[JointState] = []
    g.node.create_subscription(JointState, "joint_states", states.append,
                               qos_profile_sensor_data)
    g.spin_until(lambda: len(states) >= 20, 20, "joint_states")
    names = list(default_robot().joints)
    assert list(states[-1].name) == names
    np.testing.assert_allclose(states[-1].position, MEASURED, rtol=1e-6)
    stamps = [s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 for s in states]
    assert all(b > a for a, b in itertools.pairwise(stamps))
    assert list(krc.answers[-1]["intData"][14:]) == [30, 10]  # start request, joint imp.
    np.testing.assert_array_equal(krc.answers[-1]["jntPos"], SETPOINT)  # monitor: mirrored

    krc.state, krc.ack = fp.STATE_CMD, fp.KRL_ACK_STARTED
    imp = default_robot().impedance
    target = MEASURED.astype(float) + 0.01
    pub = g.node.create_publisher(JointImpedanceCommand, "joint_impedance_command", 10)
    g.spin_until(lambda: pub.get_subscription_count() > 0, 10, "the command subscription")
    msg = JointImpedanceCommand(name=names, position=target.tolist(),
                                stiffness=list(imp.stiffness), damping=list(imp.damping))

    def on_wire() -> bool:
        pub.publish(msg)
        return bool(krc.answers) and np.allclose(krc.answers[-1]["jntPos"], target, atol=1e-6)

    g.spin_until(on_wire, 10, "the command on the wire")
    ans = krc.answers[-1]
    assert int(ans["cmdFlags"]) == fp.JOINT_IMPEDANCE_FLAGS
    expected = np.array(imp.damping) / (2 * np.sqrt(np.array(imp.stiffness) * M_DIAG))
    np.testing.assert_allclose(ans["jntDamping"], expected, rtol=1e-6)

    info = g.call(g.client(GetDriverInfo, "driver/info"), GetDriverInfo.Request())
    status = {kv.key: kv.value for kv in info.status}
    assert info.mode == "hardware" and info.state_rate == pytest.approx(125.0)
    assert not info.lockstep and info.driver == "fri_driver"
    assert status["fri_state"] == "command" and status["quality"] == "perfect"
    assert status["strategy"] == "joint impedance" and status["krl_ack"] == "started"
    for key in ("answered", "missed", "refused_size", "refused_id", "krc_answer_rate",
                "krc_latency", "krc_jitter", "krc_miss_rate", "turnaround_p99_ms",
                "answer_rate", "miss_rate", "period_ms", "jitter_ms"):
        assert key in status, key
    assert int(status["answered"]) > 20

    n = len(krc.answers)
    assert g.stop("fri_driver") == 0
    stops = [int(a["intData"][fp.KRL_REQUEST_INDEX]) for a in krc.answers[n:]]
    assert fp.KRL_REQUEST_STOP in stops  # monitor mode asked for on the way out
