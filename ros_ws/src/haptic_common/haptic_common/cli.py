"""The tail every command-line client shares: one node, its exit codes, Ctrl-C, shutdown.

    def main(argv=None) -> int:
        args, ros_args = parser.parse_known_args(argv)
        return run_client("identify_cli", ros_args, lambda node: body(node, args))

Exit codes: 0 done, 1 the graph failed (a `failures` exception: its message on stderr, named
by the program), 2 bad input (an `errors` exception, "error: ..."), 130 Ctrl-C. With
`ctrl_c_cancels` (the default) rclpy installs no signal handler, so a Ctrl-C arrives as
KeyboardInterrupt while the context is still alive: the running goal is cancelled through it
(haptic_common.glance_client, spinning.run_action) before the program ends. The node is
destroyed and rclpy shut down on every path.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def run_client(name: str, ros_args: Sequence[str], body: Callable[[Node], int | None], *,
               failures: tuple[type[BaseException], ...] = (),
               errors: tuple[type[BaseException], ...] = (),
               interrupted: str | None = None, ctrl_c_cancels: bool = True,
               on_exit: Callable[[], None] | None = None) -> int:
    """Run `body(node)` on a node called `name`; its return value (None: 0) is the exit code.
    `interrupted`: what to print on Ctrl-C; `on_exit`: run first on every path (a progress
    bar to close)."""
    pending = [on_exit] if on_exit is not None else []

    def close() -> None:  # once, before any message (a progress bar would garble it)
        while pending:
            pending.pop()()

    options = SignalHandlerOptions.NO if ctrl_c_cancels else SignalHandlerOptions.ALL
    rclpy.init(args=list(ros_args), signal_handler_options=options)
    node = Node(name)
    try:
        code = body(node)
        return EXIT_OK if code is None else int(code)
    except errors as exc:
        close()
        print(f"{name}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except failures as exc:
        close()
        print(f"{name}: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        close()
        if interrupted:
            print(f"{name}: {interrupted}", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        close()
        node.destroy_node()
        rclpy.try_shutdown()

