"""The one `execute_glance` client: the agent, the dataset collector and the live environment
all glance through it.

What it does for every goal:
- **Acceptance**, asked again once (ACCEPT_TRIES x ACCEPT_TIMEOUT_S): DDS discovery can drop the
  answer to a client the server has not matched yet.
- **Liveness by feedback.** The glance server sends feedback at 10 Hz wall while a goal runs
  (also while it waits for its inputs), so a running goal without feedback for
  FEEDBACK_TIMEOUT (FIRST_FEEDBACK_TIMEOUT before its first) means the server is gone or
  stopped: the goal is cancelled (in case the server comes back) and GlanceLost raised. If
  this process itself stalled (its wait loop ran late by more than FEEDBACK_TIMEOUT), the
  silence is not the server's: for STALL_GRACE_S the limit is STALL_GRACE_S (DDS re-sends
  what a stopped reader missed only at its next heartbeat, seconds later).
- **BUSY** (another client's glance, or one whose acceptance was lost, still runs) is sent
  again every BUSY_RETRY_S until `busy_for` (default: the whole timeout) has passed; the
  BUSY result is then returned.
- Every wait is bounded: acceptance, feedback and `timeout` (GlanceTimeout).

The result comes back whatever its outcome; `touched(result)` says whether it is a glance that
touched (SUCCESS or a contact stop: HIGH_FORCE, DEVIATION, NO_CONTACT, STALLED, TIMEOUT) rather
than one that tells nothing about the object (INVALID, BUSY, ERROR, CANCELED).

The client's node is spun by another thread (`spin=None`, the nodes' io helper), or by this
call (`spin=node`, a script's single node).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import rclpy
from haptic_msgs.action import ExecuteGlance
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from .spinning import ACCEPT_TIMEOUT_S, CANCEL_WAIT_S, SafeActionClient

R = ExecuteGlance.Result
ACTION = "execute_glance"
ACCEPT_TRIES = 2  # a lost acceptance is asked for again once
FEEDBACK_TIMEOUT = 1.0  # s wall without feedback during a goal: the server is lost
# s wall to the first feedback of a goal: a just (re)started server's feedback publisher may
# still be in discovery with this client (seen: > 1 s on a loaded machine)
FIRST_FEEDBACK_TIMEOUT = ACCEPT_TIMEOUT_S
STALL_GRACE_S = 10.0  # s: the feedback limit after this process stalled (see the docstring)
BUSY_RETRY_S = 0.5  # s between BUSY answers and the next try
POLL_S = 0.05  # s: how often a waiting goal looks at its result, feedback and deadline
NO_TOUCH = (R.INVALID, R.BUSY, R.ERROR, R.CANCELED)


class GlanceError(RuntimeError):
    """A glance that did not come back with a result."""


class GlanceUnavailable(GlanceError):
    """No execute_glance server, or it did not accept (or rejected) the goal."""


class GlanceLost(GlanceError):
    """The server stopped sending feedback during the goal."""


class GlanceTimeout(GlanceError):
    """No result within the timeout."""


def touched(result: ExecuteGlance.Result) -> bool:
    """Whether the glance touched (its result tells something about the object)."""
    return result.outcome not in NO_TOUCH


class GlanceClient:
    """execute_glance goals with the policy of the module docstring."""

    def __init__(self, node: Node, spin: Node | None = None, action: str = ACTION) -> None:
        self.client = SafeActionClient(node, ExecuteGlance, action)
        self.name = self.client._action_name
        self._spin = spin
        # spinning it here: an executor of the node's own context (it may not be the default)
        self._executor = None if spin is None else SingleThreadedExecutor(context=spin.context)
        self._stalled_at = -float("inf")  # monotonic time this process last found it stalled

    def wait_for_server(self, timeout: float) -> bool:
        return self.client.wait_for_server(timeout_sec=timeout)

    def glance(self, zone: str, x: float, phi: float, timeout: float,
               busy_for: float | None = None) -> ExecuteGlance.Result:
        """One glance's result (BUSY retried, see the docstring); raises GlanceError."""
        deadline = time.monotonic() + timeout
        busy_until = deadline if busy_for is None else time.monotonic() + busy_for
        goal = ExecuteGlance.Goal(zone=zone, x=float(x), phi=float(phi))
        while True:
            res = self._goal(goal, deadline, timeout)
            if res.outcome != R.BUSY or time.monotonic() + BUSY_RETRY_S > busy_until:
                return res
            time.sleep(BUSY_RETRY_S)

    # ------------------------------------------------------------------ one goal
    def _waiter(self, future) -> Callable[[float], bool]:
        """wait(t): until `future` is done (False after t s), spinning the node if it is ours."""
        if self._spin is not None:
            def spin_wait(t: float) -> bool:
                end = time.monotonic() + t
                while not future.done():
                    left = end - time.monotonic()
                    if left <= 0:
                        return False
                    rclpy.spin_once(self._spin, executor=self._executor,
                                    timeout_sec=min(POLL_S, left))
                return True
            return spin_wait
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        return done.wait

    def _goal(self, goal, deadline: float, timeout: float) -> ExecuteGlance.Result:
        last = {"feedback": time.monotonic(), "limit": FIRST_FEEDBACK_TIMEOUT}

        def on_feedback(_msg) -> None:
            last["feedback"], last["limit"] = time.monotonic(), FEEDBACK_TIMEOUT

        handle = None
        for _ in range(ACCEPT_TRIES):
            sent = self.client.send_goal_async(goal, feedback_callback=on_feedback)
            if self._waiter(sent)(min(ACCEPT_TIMEOUT_S, max(0.0, deadline - time.monotonic()))):
                handle = sent.result()
                break
        if handle is None:
            raise GlanceUnavailable(f"'{self.name}' did not accept the glance in "
                                    f"{ACCEPT_TRIES} x {ACCEPT_TIMEOUT_S:g} s: is the glance "
                                    "controller running?")
        if not handle.accepted:
            raise GlanceUnavailable(f"'{self.name}' rejected the glance")
        result = handle.get_result_async()
        wait = self._waiter(result)
        last["feedback"] = tick = time.monotonic()
        try:
            while not wait(POLL_S):
                now = time.monotonic()
                if now - tick > FEEDBACK_TIMEOUT:  # this process stalled, not the server
                    last["feedback"], self._stalled_at = now, now
                tick = now
                limit = STALL_GRACE_S if now - self._stalled_at < STALL_GRACE_S \
                    else last["limit"]
                if now - last["feedback"] > limit:
                    raise GlanceLost(f"lost the glance controller: no feedback from "
                                     f"'{self.name}' for {now - last['feedback']:.1f} s during "
                                     "a glance (is glance_controller running?)")
                if now > deadline:
                    raise GlanceTimeout(f"no result from '{self.name}' in {timeout:g} s")
        except GlanceError:
            handle.cancel_goal_async()
            raise
        except KeyboardInterrupt:  # Ctrl-C: cancel, and let the glance go back up first
            handle.cancel_goal_async()
            try:
                wait(CANCEL_WAIT_S)
            except KeyboardInterrupt:
                pass
            raise
        return result.result().result
