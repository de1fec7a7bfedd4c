"""Spinning patterns shared by the nodes and command-line clients.

- `helper_node` + `spin_with_helper`: a node whose action handlers block (a glance runs for
  seconds) runs on a small multi-threaded executor, and its high-rate subscriptions and its
  clients live on a helper node spun by its own single-threaded executor in a thread. Why:
  rclpy 7.1's executors re-run a pending coroutine task before waiting on anything else, so an
  `async` handler awaiting a Future starves every subscription (measured: 0 messages while it
  waits), and a multi-threaded executor delivered 7 of 750 sensor messages in 6 s at 100 %
  CPU. The helper gets the process's arguments (remaps, namespace, node-specific remaps of the
  main node), so `--ros-args -r tactile/image:=/myrmex/image` reaches its topics.
- `events_executor` + `spin_events`: rclpy's EventsExecutor (``rclpy.experimental``) for every
  single-threaded spin: the SingleThreadedExecutor rebuilds its wait set (every entity and its
  QoS event handlers) in Python for each message, ~3x the CPU per message (py-spy: 33-58 % of
  a node's CPU in `_wait_for_ready_callbacks`). Its `spin()` busy-waits when idle, so it is
  looped on `spin_once(timeout)`.
- `call`, `run_action`: blocking service / action calls from a plain script's node, with a
  deadline; `wait_future`: the same from a thread while another thread spins the client's node.
"""

from __future__ import annotations

import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.action import ActionClient
from rclpy.executors import Executor, ExternalShutdownException, MultiThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.task import Future

REMAP_FLAGS = ("-r", "--remap")
CANCEL_WAIT_S = 15.0  # s: a cancelled glance still goes back up
ACCEPT_TIMEOUT_S = 5.0  # s: goal acceptance takes ~5 ms; longer means the answer was lost
IDLE_WAKE_S = 0.1  # s: an idle events loop looks at shutdown this often


class SafeActionClient(ActionClient):
    """An ActionClient whose goals may be sent while another thread spins its node.

    rclpy 7.1.6's `send_goal_async` sends the goal and only then registers the future for
    the answer: an acceptance the spinning thread handles in that gap is dropped ("Ignoring
    unexpected goal response") and the goal waits `run_action`'s re-ask (seen in 1 of ~17
    goals). One lock around sending and around handling the answers closes the gap."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._send_lock = threading.Lock()

    def send_goal_async(self, *args: Any, **kwargs: Any):
        with self._send_lock:
            return super().send_goal_async(*args, **kwargs)

    async def execute(self, taken_data: Any) -> None:
        with self._send_lock:
            await super().execute(taken_data)


def node_remaps(node_name: str, argv: Sequence[str]) -> list[str]:
    """The `from:=to` rules of `argv`'s `--ros-args` sections aimed at node `node_name`
    (`node_name:from:=to`), without the node prefix; `__node` renames excluded."""
    rules, in_ros, it = [], False, iter(argv)
    for tok in it:
        if tok == "--ros-args":
            in_ros = True
        elif tok == "--":
            in_ros = False
        elif in_ros and tok in REMAP_FLAGS:
            rule = next(it, "")
            prefix, sep, rest = rule.partition(":")
            if sep and not prefix.startswith("/") and prefix == node_name and ":=" in rest \
                    and not rest.startswith("__node"):
                rules.append(rest)
    return rules


def helper_node(node: Node, suffix: str, argv: Sequence[str] | None = None) -> Node:
    """A helper node `<node's name>_<suffix>` in the same context that follows every remap the
    process got: global ones and namespaces (global arguments) and the main node's
    node-specific ones (copied into the helper's own arguments)."""
    argv = sys.argv if argv is None else argv
    local = ["--ros-args", "-r", f"__node:={node.get_name()}_{suffix}"]
    for rule in node_remaps(node.get_name(), argv):
        local += ["-r", rule]
    return Node(f"{node.get_name()}_{suffix}", context=node.context, cli_args=local,
                use_global_arguments=True)


def log_at(node: Node, level: str, text: str) -> None:
    """Log `text` at `level` (info, warning/warn, error) from a core's log callback: one call
    site per severity, as rclpy requires; after shutdown (rosout gone) on stderr."""
    if not node.context.ok():
        print(f"[{level}] {node.get_name()}: {text}", file=sys.stderr)
    elif level == "info":
        node.get_logger().info(text)
    elif level in ("warning", "warn"):
        node.get_logger().warning(text)
    else:
        node.get_logger().error(text)


def init(name: str, args: list[str] | None = None) -> bool:
    """`rclpy.init(args)` after checking the params files `args` (default sys.argv) name: a
    missing or malformed one prints `<name>: error: ...` naming it and returns False."""
    from rclpy._rclpy_pybind11 import RCLError

    from .parameters import ParameterFileError, check_files

    try:
        check_files(args)
        rclpy.init(args=args)
    except (ParameterFileError, RCLError) as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return False
    return True


def build(make_node: Callable[[], Node], name: str, args: list[str] | None = None,
          errors: tuple[type[BaseException], ...] = (ValueError,)) -> Node | None:
    """The node `make_node()` builds, its params files checked against what it declares; None
    (`<name>: error: ...` printed, rclpy shut down) for a bad parameter: a value of the wrong
    type, one `make_node` refuses (`errors`), or an unknown key in a params file."""
    from rclpy.exceptions import ParameterException

    from .parameters import ParameterFileError, check_declared, describe

    node = None
    try:
        node = make_node()
        check_declared(node, args)
        return node
    except ParameterFileError as exc:
        msg = str(exc)
    except ParameterException as exc:
        msg = describe(exc, args)
    except errors as exc:
        msg = str(exc)
    print(f"{name}: error: {msg}", file=sys.stderr)
    if node is not None:
        node.destroy_node()
    rclpy.try_shutdown()
    return None


def run_node(make_node: Callable[[], Node], name: str, args: list[str] | None = None,
             errors: tuple[type[BaseException], ...] = (ValueError,)) -> int:
    """The `main` of a single-threaded node: init, build (a bad params file or parameter:
    print it, exit 2; see `init` and `build`), spin until Ctrl-C or shutdown, clean up; 0 on
    a clean stop."""
    if not init(name, args):
        return 2
    node = build(make_node, name, args, errors)
    if node is None:
        return 2
    executor = events_executor(node)
    try:
        spin(executor)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def run_loop_node(node: Node) -> int:
    """Run `node.run()` (its own loop: a driver's cycles, an emulator's physics) in this
    thread while an events executor spins the node in another, until shutdown; then
    `node.close()` and destroy it. 0 on a clean stop, 1 when a callback raised (the whole node
    goes down then, never half of it)."""
    executor = events_executor(node)
    failed: list[BaseException] = []
    spinner = threading.Thread(target=_spin_or_fail, args=(executor, failed),
                               name="ros-executor")
    spinner.start()
    try:
        node.run()  # type: ignore[attr-defined]
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy.ok():  # a publish racing the SIGINT/SIGTERM shutdown is a clean stop
            raise
    finally:
        _shutdown()  # wakes the executor thread; join it before tearing down
        spinner.join(timeout=5.0)
        executor.shutdown()
        node.close()  # type: ignore[attr-defined]
        node.destroy_node()
    return 1 if failed else 0


def _shutdown() -> None:
    """rclpy.try_shutdown, quiet when rclpy's own signal handler shut down first."""
    try:
        rclpy.try_shutdown()
    except RCLError:  # "rcl_shutdown already called": the SIGINT handler won the race
        pass


def _spin_or_fail(executor: Executor, failed: list[BaseException]) -> None:
    try:
        spin_events(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:
        failed.append(exc)
        traceback.print_exc()
        _shutdown()


def events_executor(*nodes: Node) -> Executor:
    """An EventsExecutor (in the nodes' context) with `nodes` added."""
    executor = EventsExecutor(context=nodes[0].context if nodes else None)
    for node in nodes:
        executor.add_node(node)
    return executor


def spin_events(executor: Executor, until: Callable[[], bool] | None = None) -> None:
    """Run `executor` until shutdown (or `until()`), waking every IDLE_WAKE_S when idle."""
    context = executor.context
    while context.ok() and not (until is not None and until()):
        executor.spin_once(timeout_sec=IDLE_WAKE_S)


def spin(executor) -> None:
    """Spin until shutdown; Ctrl-C and a shutdown racing the spin end it quietly. An
    EventsExecutor is looped on `spin_once` (its `spin()` busy-waits)."""
    try:
        if isinstance(executor, MultiThreadedExecutor):
            executor.spin()
        else:
            spin_events(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # a helper thread racing rclpy's shutdown (invalid context)
        if rclpy.ok():
            raise


def spin_with_helper(node: Node, helper: Node, helper_name: str = "helper",
                     threads: int = 3) -> None:
    """Spin `node` on a small multi-threaded executor and `helper` on its own thread until
    shutdown, then shut everything down and destroy both nodes. A params file that sets a
    parameter `node` does not declare ends the process first (exit 2, the file named). A
    callback of `helper` that raises takes the whole process down (exit 1, its traceback
    printed), never half of it: a node whose helper thread died kept serving its action,
    answering every request "no data" while it looked alive."""
    from .parameters import ParameterFileError, check_declared

    try:
        check_declared(node)
    except ParameterFileError as exc:
        print(f"{node.get_name()}: error: {exc}", file=sys.stderr)
        helper.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown()
        raise SystemExit(2) from None
    io_executor = events_executor(helper)
    failed: list[BaseException] = []

    def run_io() -> None:
        try:
            spin(io_executor)
        except Exception as exc:
            failed.append(exc)
            print(f"{helper.get_name()}: error: a callback raised; shutting the node down",
                  file=sys.stderr)
            traceback.print_exc()
            rclpy.try_shutdown()

    io_thread = threading.Thread(target=run_io, name=helper_name, daemon=True)
    io_thread.start()
    executor = MultiThreadedExecutor(num_threads=threads)
    executor.add_node(node)
    try:
        spin(executor)
    finally:
        rclpy.try_shutdown()
        io_thread.join(timeout=5.0)
        io_executor.shutdown()
        executor.shutdown()
        helper.destroy_node()
        node.destroy_node()
    if failed:
        raise SystemExit(1)


def call(node: Node, client, request, timeout: float):
    """Call a service and spin `node` until the answer; TimeoutError after `timeout` s."""
    future = client.call_async(request)
    try:
        return spin_until(node, future, timeout, f"no answer from '{client.srv_name}'")
    except TimeoutError:
        client.remove_pending_request(future)
        raise


def spin_until(node: Node, future: Future, timeout: float, what: str) -> Any:
    """Spin `node` until `future` is done; its result, or TimeoutError naming `what`."""
    deadline = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what} in {timeout:g} s")
        rclpy.spin_once(node, timeout_sec=0.05)
    return future.result()


def wait_future(future: Future, timeout: float, what: str) -> Any:
    """Block this thread until `future` (completed by another thread's executor) is done."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    if not done.wait(timeout):
        raise TimeoutError(f"{what} in {timeout:g} s")
    return future.result()


class ActionRejected(RuntimeError):
    """The action server rejected the goal."""


def run_action(client: ActionClient, goal, timeout: float,
               feedback: Callable[[Any], None] | None = None,
               node: Node | None = None, accept_timeout: float = ACCEPT_TIMEOUT_S
               ) -> tuple[Any, int]:
    """Send `goal` and wait for its result: (result, GoalStatus code).

    With `node`, spins it here (a script); without, another thread spins the client's node.
    On timeout the goal is cancelled and TimeoutError raised; ActionRejected if rejected.
    An acceptance that does not come within `accept_timeout` is asked for again with a new goal
    (DDS discovery can drop the answer to a client the server has not matched yet: seen once in
    ~10 runs, right after start-up; the server may then still run the first goal, and answer
    the second BUSY).
    Ctrl-C (KeyboardInterrupt) cancels the goal and waits up to CANCEL_WAIT_S for it to end
    (a glance goes back up first) before it propagates.
    """
    name = client._action_name

    def wait(fut: Future, t: float, what: str) -> Any:
        if node is not None:
            return spin_until(node, fut, t, what)
        return wait_future(fut, t, what)

    deadline = time.monotonic() + timeout
    cb = (lambda msg: feedback(msg.feedback)) if feedback is not None else None
    while True:
        left = deadline - time.monotonic()
        try:
            handle = wait(client.send_goal_async(goal, feedback_callback=cb),
                          min(accept_timeout, max(left, 0.0)),
                          f"'{name}' did not accept the goal")
            break
        except TimeoutError:
            if time.monotonic() + 0.1 >= deadline:
                raise TimeoutError(f"'{name}' did not accept the goal in {timeout:g} s") from None
    if not handle.accepted:
        raise ActionRejected(f"'{name}' rejected the goal")
    result = handle.get_result_async()
    try:
        res = wait(result, max(0.0, deadline - time.monotonic()), f"no result from '{name}'")
    except TimeoutError:
        handle.cancel_goal_async()
        raise
    except KeyboardInterrupt:
        handle.cancel_goal_async()
        try:
            wait(result, CANCEL_WAIT_S, f"'{name}' did not end after the cancel")
        except (TimeoutError, KeyboardInterrupt):
            pass
        raise
    return res.result, res.status
