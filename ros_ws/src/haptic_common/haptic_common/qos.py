"""QoS for tools that subscribe to whatever the graph publishes (recorder, bridge) and replay it.

A recorder must match every publisher of a topic: a reliable subscription never hears a
best-effort publisher, and a volatile one misses what a transient-local publisher latched
(/tf_static, /robot_description). The rule is rosbag2's: reliable only if every publisher is,
transient local only if every publisher is. Bags keep each publisher's offered QoS in the
rosbags form (`rosbags.interfaces.Qos`) so `ros2 bag play` and our player can offer it again.
"""

from __future__ import annotations

from collections.abc import Sequence

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

SUBSCRIPTION_DEPTH = 100  # a recorder's queue: bursts of 125 Hz streams must not overflow it


def adapted_qos(offered: Sequence[QoSProfile], depth: int = SUBSCRIPTION_DEPTH) -> QoSProfile:
    """A subscription QoS compatible with every offered profile (rosbag2's adaptation)."""
    reliable = bool(offered) and all(
        q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _time(duration: Duration) -> QosTime:
    sec, nsec = divmod(int(duration.nanoseconds), 1_000_000_000)
    return QosTime(sec=sec, nsec=nsec)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """rclpy profile -> the rosbags record stored in metadata.yaml and the MCAP channel."""
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=_time(profile.deadline),
        lifespan=_time(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def from_bag_qos(qos: Sequence[Qos], depth: int = 10) -> QoSProfile:
    """The profile a player offers for a recorded topic: reliable / transient local when every
    recorded publisher was (so latched topics latch again), else best effort / volatile."""
    reliable = bool(qos) and all(q.reliability == QosReliability.RELIABLE for q in qos)
    latched = bool(qos) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in qos)
    profile = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max([depth, *(q.depth for q in qos)]),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        liveliness=LivelinessPolicy.AUTOMATIC,
    )
    return profile
