"""`foxglove_bridge`: the live graph in Foxglove (the role of ROS's foxglove_bridge).

Every `discovery_period` s it reads the graph's topics, and subscribes each new selected one
raw (serialized CDR, never deserialized here) with a QoS its publishers match; foxglove_bridge.py
advertises it as a Foxglove channel and forwards each message. `log_time` is the receive time on
this node's clock in ns (wall time; the sim's time with `use_sim_time:=true`), not the header
stamp: not every type has a header, and Foxglove orders a live stream by arrival anyway.
Parameters: config/foxglove_bridge.yaml; a bad one is an error before anything listens (exit 2).
One single-threaded executor runs discovery and every subscription (no async callbacks: rclpy
7.1 starves them, haptic_common.spinning); foxglove-sdk's server runs its own threads.
"""

from __future__ import annotations

import sys

from haptic_common.interfaces import message_class
from haptic_common.spinning import run_node
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .foxglove_bridge import (
    DEFAULTS,
    LATCH_DEPTH,
    BridgeCore,
    BridgeParams,
    BridgeStartError,
    Plan,
    PublisherQos,
)

LIST_PARAMETERS = ("topics", "exclude")  # typed: rclpy cannot infer a type from []
SUB_DEPTH = 10  # messages queued per subscription while the executor is busy


class FoxgloveBridgeNode(Node):
    """Thin ROS shell around BridgeCore: discovery, QoS, raw subscriptions, the clock."""

    def __init__(self) -> None:
        super().__init__("foxglove_bridge")
        raw = {k: self.declare_parameter(k, Parameter.Type.STRING_ARRAY if k in LIST_PARAMETERS
                                         else v).value for k, v in DEFAULTS.items()}
        params = BridgeParams.from_dict(raw)
        self.core = BridgeCore(params)
        self.subs: dict[str, object] = {}
        port = self.core.start()  # last: a bad parameter above means nothing listens
        self.timer = self.create_timer(params.discovery_period, self.discover)
        log = self.get_logger()
        what = (f"topics {list(params.topics)}" if params.topics else "every topic") + (
            f" but {[rx.pattern for rx in params.exclude]}" if params.exclude else "")
        log.info(f"Foxglove WebSocket server at {params.url(port)} (Foxglove: Open connection -> "
                 f"Foxglove WebSocket), bridging {what}, discovery every "
                 f"{params.discovery_period:g} s")
        if not params.loopback:
            log.warning(f"listening on {params.host}: reachable from the network, and the "
                        "server has no authentication")

    def _publisher_qos(self, topic: str) -> list[PublisherQos]:
        return [PublisherQos(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE,
                             i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL)
                for i in self.get_publishers_info_by_topic(topic)]

    def discover(self) -> None:
        """Bridge the topics that appeared since the last discovery."""
        plans, warnings = self.core.plan(self.get_topic_names_and_types(), self._publisher_qos)
        for text in warnings:
            self.get_logger().warning(text)
        for plan in plans:
            self._bridge(plan)

    def _bridge(self, plan: Plan) -> None:
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=LATCH_DEPTH if plan.transient_local else SUB_DEPTH,
            reliability=(ReliabilityPolicy.RELIABLE if plan.reliable
                         else ReliabilityPolicy.BEST_EFFORT),
            durability=(DurabilityPolicy.TRANSIENT_LOCAL if plan.transient_local
                        else DurabilityPolicy.VOLATILE))
        bridged = self.core.open(plan)
        clock, forward = self.get_clock(), self.core.forward

        def on_message(data: bytes) -> None:
            forward(bridged, data, clock.now().nanoseconds)

        try:
            self.subs[plan.topic] = self.create_subscription(
                message_class(plan.type_name), plan.topic, on_message, qos, raw=True)
        except Exception as exc:  # any rcl failure: skip this topic, keep going
            self.core.close(plan.topic)
            self.core.skipped[plan.topic] = str(exc)
            self.get_logger().warning(f"not bridging {plan.topic}: cannot subscribe: {exc}")
            return
        self.get_logger().info(
            f"bridging {plan.topic} ({plan.type_name}, "
            f"{'reliable' if plan.reliable else 'best effort'}"
            f"{', transient local' if plan.transient_local else ''})")

    def destroy_node(self) -> None:
        counts = ", ".join(f"{t} {b.forwarded}" for t, b in sorted(self.core.bridged.items()))
        # print: after Ctrl-C the context is already shut down, so /rosout would refuse it
        print(f"foxglove_bridge: stopped; messages received per topic: {counts or 'none'}",
              flush=True)
        self.core.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(FoxgloveBridgeNode, "foxglove_bridge", args,
                    errors=(ValueError, BridgeStartError))


if __name__ == "__main__":
    sys.exit(main())
