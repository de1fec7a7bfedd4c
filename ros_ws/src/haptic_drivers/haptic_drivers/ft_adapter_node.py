"""`ft_adapter`: the F/T driver's raw wrench as the contract's `ft_sensor/wrench`.

Subscribes `ft_sensor/raw` (geometry_msgs/WrenchStamped) and publishes `ft_sensor/wrench`
(WrenchStamped, frame `ft_frame`) with the input's stamp, both with sensor-data QoS. Sign, bias
and low-pass are plain Python in ft_adapter.py; time is the reading's stamp, so the filter
follows the driver's clock. Service `ft_sensor/tare` (std_srvs/Trigger) starts a tare over the
next `tare_samples` readings and answers at once (a tare is an operator action: the glance
controller tares itself per glance). A reading that fails a check is logged (throttled) and
dropped. One single-threaded executor serves the topic and the service, so they never race.
"""

from __future__ import annotations

import sys

from geometry_msgs.msg import WrenchStamped
from haptic_common.messages import to_seconds, wrench_to_msg
from haptic_common.spinning import run_node
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from std_srvs.srv import Trigger

from .ft_adapter import DEFAULTS, FtAdapter, FtParams


class FtAdapterNode(Node):
    """Thin ROS shell around FtAdapter."""

    def __init__(self) -> None:
        super().__init__("ft_adapter")
        params = {k: self.declare_parameter(k, v).value for k, v in DEFAULTS.items()}
        self.frame_id = str(self.declare_parameter("ft_frame", "ft_sensor").value)
        self.tare_samples = int(self.declare_parameter("tare_samples", 50).value)
        if self.tare_samples < 1:
            raise ValueError(f"tare_samples must be >= 1, got {self.tare_samples}")
        self.adapter = FtAdapter(FtParams.from_dict(params))
        self.rejected = 0
        self.pub = self.create_publisher(WrenchStamped, "ft_sensor/wrench",
                                         qos_profile_sensor_data)
        self.sub = self.create_subscription(WrenchStamped, "ft_sensor/raw", self._on_raw,
                                            qos_profile_sensor_data)
        self.srv = self.create_service(Trigger, "ft_sensor/tare", self._on_tare)
        p = self.adapter.params
        self.get_logger().info(
            f"{self.sub.topic_name} -> {self.pub.topic_name} (frame {self.frame_id}): sign "
            f"{p.sign:+d}, low-pass {f'{p.cutoff_hz:g} Hz' if p.cutoff_hz else 'off'}, "
            f"no bias until {self.srv.srv_name} ({self.tare_samples} readings)")

    def _on_raw(self, msg: WrenchStamped) -> None:
        f, tq = msg.wrench.force, msg.wrench.torque
        was_taring = self.adapter.taring
        try:
            r = self.adapter.update((f.x, f.y, f.z), (tq.x, tq.y, tq.z),
                                    to_seconds(msg.header.stamp))
        except ValueError as exc:
            self.rejected += 1
            self.get_logger().error(f"dropped a reading on {self.sub.topic_name} "
                                    f"({self.rejected} so far): {exc}",
                                    throttle_duration_sec=1.0)
            return
        if was_taring and not self.adapter.taring:
            force, torque = self.adapter.bias
            self.get_logger().info(f"tared: bias force {force.round(4).tolist()} N, torque "
                                   f"{torque.round(5).tolist()} N m")
        out = WrenchStamped(wrench=wrench_to_msg(r.force, r.torque))
        out.header.stamp = msg.header.stamp
        out.header.frame_id = self.frame_id
        self.pub.publish(out)

    def _on_tare(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self.adapter.last_time is None:
            res.success = False
            res.message = f"no reading on {self.sub.topic_name} yet: nothing to tare"
            self.get_logger().warning(res.message)
            return res
        restarted = self.adapter.taring
        self.adapter.tare(self.tare_samples)
        res.success = True
        res.message = (f"{'restarted: ' if restarted else ''}taring over the next "
                       f"{self.tare_samples} readings")
        self.get_logger().info(res.message)
        return res


def main(args: list[str] | None = None) -> int:
    return run_node(FtAdapterNode, "ft_adapter", args)


if __name__ == "__main__":
    sys.exit(main())
