"""The one arm-driver shell (haptic_drivers.arm_driver_node) over a fake backend, no physics:
the guard and the backend's own refusals are counted and hold the last command, a stale stream
holds the measured position, lockstep steps once per answered state (lockstep_lag 0 and 1),
the held state is published again while waiting, and run_driver's exits."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from haptic_bringup.processes import DomainLease
from haptic_description.command_guard import CommandGuard
from haptic_drivers.arm_backend import ArmState
from haptic_drivers.arm_driver_node import ArmDriverNode
from haptic_msgs.msg import JointImpedanceCommand
from haptic_msgs.srv import GetDriverInfo

JOINTS = [f"j{i}" for i in range(1, 8)]
T0 = 1.0  # s: the fake's first state (a stamp of 0 means "unstamped")


class Fake:
    """A backend that records what the shell asks of it; `p`: its parameters (lockstep, and
    optional clock, wrench, tactile, timeout, fail: a device error)."""

    mode = "fake"

    def __init__(self, p, logger):
        if p.get("fail"):
            raise OSError("no such device: " + str(p["fail"]))
        self.lockstep = bool(p["lockstep"])
        self.clock = bool(p.get("clock", True))
        self.carries_wrench = bool(p.get("wrench", True))
        self.carries_tactile = bool(p.get("tactile", True))
        self.state_rate, self.tactile_rate = 100.0, 50.0
        self.command_guard = CommandGuard([f"j{i}" for i in range(1, 8)], [-2.0] * 7,
                                          [2.0] * 7, [1000.0] * 7, [100.0] * 7, 0.15,
                                          float(p.get("timeout", 0.5)))
        self.t, self.q = 1.0, np.zeros(7)
        self.applied, self.holds, self.cycles, self.closed = [], 0, 0, False
        self.status_thread = None

    def measured(self):
        return self.q

    def apply(self, q, stiffness, damping):
        if damping is not None and (damping > 50.0).any():
            raise ValueError("damping above what the device expresses")
        self.applied.append(np.array(q))

    def hold(self):
        self.holds += 1

    def cycle(self, timeout):
        self.cycles += 1
        self.t = round(self.t + 0.01, 9)  # 10 ms cycles
        if self.applied:
            self.q = self.applied[-1]
        return self.state()

    def state(self):
        image = np.full((16, 16), 0.25, np.float32) if self.carries_tactile else None
        return ArmState(self.t, self.q.copy(), np.zeros(7), np.zeros(7), np.ones(3),
                        np.zeros(3), image)

    def status(self):
        self.status_thread = threading.current_thread().name
        return {"quality": "perfect", "cycles": self.cycles}

    def attach(self, node, shell):
        self.shell = shell

    def close(self):
        self.closed = True
        print("fake closed", flush=True)


@pytest.fixture(scope="module")
def ros_context():
    lease = DomainLease()
    rclpy.init(domain_id=lease.domain_id)
    yield
    rclpy.try_shutdown()
    lease.release()


class Recorder:
    """Stands in for a publisher: the stamps (s) and positions it was given."""

    def __init__(self) -> None:
        self.msgs: list[tuple[float, list[float]]] = []

    def publish(self, msg) -> None:
        st = msg.header.stamp
        self.msgs.append((round(st.sec + st.nanosec * 1e-9, 6), list(msg.position)))

    @property
    def stamps(self) -> list[float]:
        return [s for s, _ in self.msgs]


def shell(ros_context, **params) -> tuple[ArmDriverNode, Fake, Recorder]:
    defaults = {"lockstep": False, "lockstep_republish_period": 0.05, **params}
    node = ArmDriverNode("fake_driver", defaults, Fake)
    rec = Recorder()
    node.pub_joints = rec
    node.publish(node.backend.state())  # what run() does first
    return node, node.backend, rec


def command(q, t: float = 0.0, damping=()) -> JointImpedanceCommand:
    msg = JointImpedanceCommand(name=JOINTS, position=[float(v) for v in q],
                                damping=[float(v) for v in damping])
    msg.header.stamp.sec = int(t)
    msg.header.stamp.nanosec = round((t - int(t)) * 1e9)
    return msg


def test_a_guard_rejection_is_counted_and_the_last_command_held(ros_context):
    node, fake, _ = shell(ros_context)
    node._on_command(command(np.full(7, 0.1)))
    node._on_command(command([math.nan] * 7))  # not finite
    node._on_command(command(np.full(7, 0.5)))  # a jump of 0.4 rad from 0.1 (max 0.15)
    node._on_command(command(np.full(7, 0.2)))
    node.step()
    assert node.rejected_commands == 2
    assert [q[0] for q in fake.applied] == [0.1, 0.2]  # the refused ones never reached it
    node.destroy_node()


def test_a_command_the_backend_cannot_express_is_counted_and_leaves_the_guard(ros_context):
    node, fake, _ = shell(ros_context)
    node._on_command(command(np.full(7, 0.1)))
    node._on_command(command(np.full(7, 0.2), damping=[60.0] * 7))  # apply() refuses it
    node.step()
    assert node.rejected_commands == 1 and len(fake.applied) == 1
    np.testing.assert_array_equal(node.guard.last, np.full(7, 0.1))  # held, as the guard's
    node.destroy_node()


def test_a_stale_stream_holds_the_measured_position_once(ros_context):
    node, fake, _ = shell(ros_context, timeout=0.05)
    node._on_command(command(np.full(7, 0.1)))
    node.step()
    assert fake.holds == 0
    time.sleep(0.08)
    node.step()
    node.step()
    assert fake.holds == 1  # once, and the guard forgot the last target
    assert node.guard.last is None
    node.destroy_node()


def test_free_running_cycles_every_iteration_and_publishes_each_state(ros_context):
    node, fake, rec = shell(ros_context)
    for _ in range(3):
        assert node.step()
    assert fake.cycles == 3 and rec.stamps == [1.0, 1.01, 1.02, 1.03]
    node.destroy_node()


def test_lockstep_steps_once_per_answered_state(ros_context):
    node, fake, rec = shell(ros_context, lockstep=True)
    q = np.full(7, 0.05)
    node._on_command(command(q, T0))
    assert node.step() and fake.cycles == 1  # answers 1.0: a step to 1.01
    node._on_command(command(q * 2, T0))  # answers 1.0 again: the command changes, no step
    assert not node.step() and fake.cycles == 1 and fake.applied[-1][0] == 0.1
    node._on_command(command(q, 1.01))
    assert node.step() and fake.cycles == 2
    node._on_command(command(q, 5.0))  # later than the newest state: refused ...
    assert node.step() and fake.cycles == 3  # ... and it still answers its state
    assert node.rejected_commands == 1
    node._on_command(command(q, 1.03))  # so 5.0 was never recorded as answered
    assert node.step() and fake.cycles == 4
    node._on_command(command(q))  # unstamped: each steps
    node._on_command(command(q))
    assert node.step() and node.step() and fake.cycles == 6
    assert rec.stamps == [1.0, 1.01, 1.02, 1.03, 1.04, 1.05, 1.06]
    node.destroy_node()


def test_lockstep_lag_one_grants_one_step_ahead_once(ros_context):
    node, fake, rec = shell(ros_context, lockstep=True, lockstep_lag=1)
    q = np.full(7, 0.05)
    node._on_command(command(q, T0))
    assert node.step() and node.step()  # the command's step, then the one ahead
    assert fake.cycles == 2 and rec.stamps[-1] == 1.02
    node._on_command(command(q, 1.01))  # answers 1.01: applies from 1.02
    assert node.step() and fake.cycles == 3
    node._on_command(command(q, 1.01))
    assert not node.step() and fake.cycles == 3
    node.restart(driver_time=T0)  # a reset: the lag's step ahead is granted again
    fake.t = T0
    node._on_command(command(q, T0))
    assert node.step() and node.step() and fake.cycles == 5
    node.destroy_node()


def test_lockstep_republishes_the_held_state_while_waiting(ros_context):
    node, fake, rec = shell(ros_context, lockstep=True)
    t0 = time.monotonic()
    assert not node.step() and not node.step()
    assert time.monotonic() - t0 >= 0.1  # two republish periods of 0.05 s
    assert fake.cycles == 0 and rec.stamps == [1.0, 1.0, 1.0]  # same stamp, nothing advanced
    node.destroy_node()


def test_wait_runs_commands_as_they_come_in_free_running(ros_context):
    node, fake, _ = shell(ros_context)
    threading.Timer(0.02, node._on_command, args=(command(np.full(7, 0.1)),)).start()
    t0 = time.monotonic()
    node.wait(0.1)
    assert time.monotonic() - t0 >= 0.1 and len(fake.applied) == 1
    node.destroy_node()


def test_topics_follow_the_backend_and_driver_info_reports_it(ros_context):
    node, fake, _ = shell(ros_context, clock=False, wrench=False, tactile=False)
    topics = {p.topic_name for p in node.publishers}
    assert "/joint_states" in topics
    assert not {"/clock", "/ft_sensor/wrench", "/tactile/image"} & topics
    node._on_command(command([math.nan] * 7))
    node.step()
    box: list = []
    asker = threading.Thread(target=lambda: box.append(
        node._on_driver_info(None, GetDriverInfo.Response())))
    asker.start()
    while asker.is_alive():
        node.step()
    res = box[0]
    assert (res.driver, res.mode, res.lockstep, res.rejected_commands) == \
        ("fake_driver", "fake", False, 1)
    assert list(res.joint_names) == JOINTS and res.max_command_step == 0.15
    assert (res.state_rate, res.tactile_rate, res.command_timeout) == (100.0, 50.0, 0.5)
    assert {kv.key: kv.value for kv in res.status}["quality"] == "perfect"
    assert fake.status_thread == threading.current_thread().name  # in the cycle thread
    node.destroy_node()


def test_topics_of_a_full_backend(ros_context):
    node, _, _ = shell(ros_context)
    topics = {p.topic_name for p in node.publishers}
    assert {"/clock", "/joint_states", "/ft_sensor/wrench", "/tactile/image"} <= topics
    assert node._image_msg is not None and node._image_msg.header.frame_id == "myrmex_sensor"
    node.destroy_node()


def run_fake(tmp_path, *ros_args: str, stop_after: float | None = None):
    """run_driver over the fake in its own process: (exit code, stdout + stderr)."""
    script = tmp_path / "fake_driver.py"
    script.write_text(
        f"import sys\nsys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "from test_arm_driver_shell import Fake\n"
        "from haptic_drivers.arm_driver_node import run_driver\n"
        "defaults = {'lockstep': True, 'lockstep_lag': 0, 'fail': ''}\n"
        "sys.exit(run_driver('fake_driver', defaults, Fake))\n")
    lease = DomainLease()
    try:
        env_cmd = [sys.executable, str(script), "--ros-args", *ros_args]
        proc = subprocess.Popen(env_cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True,
                                env={**os.environ, "ROS_DOMAIN_ID": str(lease.domain_id)})
        if stop_after is not None:
            time.sleep(stop_after)
            proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
        return proc.returncode, out
    finally:
        lease.release()


def test_run_driver_exits_2_on_a_bad_parameter_or_backend_error(tmp_path):
    rc, out = run_fake(tmp_path, "-p", "lockstep_lag:=3")
    assert rc == 2 and "fake_driver: error: lockstep_lag must be 0 or 1, got 3" in out, out
    rc, out = run_fake(tmp_path, "-p", "fail:=/dev/nothing")
    assert rc == 2 and "fake_driver: error: no such device: /dev/nothing" in out, out


def test_run_driver_stops_cleanly_and_closes_the_backend(tmp_path):
    rc, out = run_fake(tmp_path, stop_after=2.0)
    assert rc == 0 and "fake closed" in out and "Traceback" not in out, out
