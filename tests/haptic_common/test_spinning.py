"""The shared client helpers: remap forwarding to helper nodes, and an action call whose
acceptance got lost is asked again instead of hanging."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
from haptic_common.spinning import ActionRejected, node_remaps, run_action
from rclpy.task import Future


def test_node_specific_remaps_are_found_for_their_node_only() -> None:
    argv = ["glance_node", "--ros-args", "-r", "glance_controller:tactile/image:=/myrmex/img",
            "-r", "other:ft_sensor/wrench:=/x", "--remap", "glance_controller:a:=b",
            "-r", "glance_controller:__node:=renamed", "-r", "global:=/g", "--", "-r", "x:y:=z"]
    assert node_remaps("glance_controller", argv) == ["tactile/image:=/myrmex/img", "a:=b"]
    assert node_remaps("other", argv) == ["ft_sensor/wrench:=/x"]


def done(value) -> Future:
    f = Future()
    f.set_result(value)
    return f


class FakeClient:
    """Loses the answer to the first goal, accepts the second."""

    _action_name = "execute_glance"

    def __init__(self, accept: bool = True) -> None:
        self.sent, self.accept = 0, accept

    def send_goal_async(self, goal, feedback_callback=None) -> Future:
        self.sent += 1
        if self.sent == 1:
            return Future()  # never answered
        result = SimpleNamespace(result=f"result of {goal}", status=4)
        return done(SimpleNamespace(accepted=self.accept,
                                    get_result_async=lambda: done(result)))


def test_a_lost_acceptance_is_asked_again() -> None:
    client = FakeClient()
    res, status = run_action(client, "goal", timeout=5.0, accept_timeout=0.2)
    assert (res, status, client.sent) == ("result of goal", 4, 2)


def test_a_rejection_and_a_dead_server_are_clear_errors() -> None:
    with pytest.raises(ActionRejected, match="rejected"):
        run_action(FakeClient(accept=False), "goal", timeout=5.0, accept_timeout=0.2)
    silent = FakeClient()
    silent.send_goal_async = lambda goal, feedback_callback=None: Future()
    with pytest.raises(TimeoutError, match=r"did not accept the goal in 0\.5 s"):
        run_action(silent, "goal", timeout=0.5, accept_timeout=0.2)
