"""Spinning patterns shared by the nodes and command-line clients.

- `spin_with_helper`: a node whose service handlers block (waiting for a glance) runs on a
  small multi-threaded executor, and its subscriptions/clients live on a helper node spun by
  its own single-threaded executor in a thread. (An `async` handler awaiting a Future starves
  every subscription of rclpy 7.1's single-threaded executor: measured.)
- `call`: a blocking service call from a plain script's node, with a deadline.
"""

from __future__ import annotations

import threading
import time

import rclpy
from rclpy.executors import (
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.node import Node


def spin(executor) -> None:
    """Spin until shutdown; Ctrl-C and a shutdown racing the spin end it quietly."""
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # a helper thread racing rclpy's shutdown (invalid context)
        if rclpy.ok():
            raise


def spin_with_helper(node: Node, helper: Node, helper_name: str = "helper") -> None:
    """Spin `node` on a 2-thread executor and `helper` on its own thread until shutdown,
    then shut everything down and destroy both nodes."""
    io_executor = SingleThreadedExecutor()
    io_executor.add_node(helper)
    io_thread = threading.Thread(target=spin, args=(io_executor,), name=helper_name,
                                 daemon=True)
    io_thread.start()
    executor = MultiThreadedExecutor(num_threads=2)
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


def call(node: Node, client, request, timeout: float):
    """Call a service and spin `node` until the answer; TimeoutError after `timeout` s."""
    future = client.call_async(request)
    deadline = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > deadline:
            client.remove_pending_request(future)
            raise TimeoutError(f"no answer from '{client.srv_name}' in {timeout:g} s")
        rclpy.spin_once(node, timeout_sec=0.05)
    return future.result()
