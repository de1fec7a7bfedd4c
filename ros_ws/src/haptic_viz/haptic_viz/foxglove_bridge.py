"""The Foxglove bridge without ROS: parameters, topic selection, QoS choice, channel bookkeeping.

The ROS shell (foxglove_bridge_node.py) discovers topics and subscribes raw (CDR bytes); this
core decides which topics to bridge and how, and owns the foxglove-sdk WebSocket server and one
`foxglove.Channel` per bridged topic (`message_encoding="cdr"`, schema `<type>` in `ros2msg`
with the full concatenated definition from `haptic_common.interfaces`), so Foxglove decodes every
type, our haptic_msgs included, without our packages. The payload is forwarded untouched.

Decisions, and why:
- A topic is bridged once it has a publisher: the subscription's QoS follows its publishers
  (reliable only if all are, transient-local only if all are), fixed at first sight.
- Transient-local ("latched") topics (/tf_static, /robot_description) keep their last
  `LATCH_DEPTH` messages and replay them to each client that subscribes later: a live
  WebSocket channel has no history, and Foxglove's 3D panel needs /tf_static.
- A vanished topic keeps its channel and subscription (it usually comes back, e.g. a restarted
  node, and the client's panels stay subscribed); a topic that reappears with another type is
  skipped with a warning.
- A topic with an unknown type or several types is skipped with one warning.
The server runs its own threads (Rust); `forward` is called from the ROS executor thread and
the replay from the server's, so the latch buffers are guarded by a lock.
"""

from __future__ import annotations

import ipaddress
import math
import re
import threading
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import foxglove
from foxglove.websocket import ChannelView, Client, ServerListener, WebSocketServer
from haptic_common.interfaces import UnknownType, message_class, message_definition

DEFAULTS: dict[str, object] = {
    "host": "127.0.0.1",       # localhost only unless configured: the server has no auth
    "port": 8765,              # 0: any free port (logged)
    "topics": [],              # exact topic names to bridge; empty: every topic
    "exclude": [],             # regexes (full match) of topics never bridged
    "discovery_period": 1.0,   # s between topic discoveries
}
SUBPROTOCOL = "foxglove.sdk.v1"  # the only WebSocket subprotocol foxglove-sdk 0.30.3 accepts
LATCH_DEPTH = 10  # messages kept per transient-local topic (one per static broadcaster, or so)
MAX_DISCOVERY_PERIOD = 60.0  # s: longer would look like a broken bridge
_HOSTNAME = re.compile(r"^[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?$")


class BridgeStartError(RuntimeError):
    """The WebSocket server could not listen (port in use, unknown host)."""


@dataclass(frozen=True)
class BridgeParams:
    """Validated parameters (see DEFAULTS)."""

    host: str
    port: int
    topics: tuple[str, ...]
    exclude: tuple[re.Pattern[str], ...]
    discovery_period: float

    @classmethod
    def from_dict(cls, raw: Mapping[str, object]) -> BridgeParams:
        """Check every value strictly; ValueError naming the parameter. `None` lists (an empty
        YAML list reaches rclpy as "not set") count as empty."""
        unknown = set(raw) - set(DEFAULTS)
        if unknown:
            raise ValueError(f"unknown parameters {sorted(unknown)}")
        p = {**DEFAULTS, **raw}
        topics, exclude = (_strings(k, [] if p[k] is None else p[k]) for k in ("topics", "exclude"))
        return cls(host=_host(p["host"]), port=_port(p["port"]),
                   topics=tuple(_topic(t) for t in topics),
                   exclude=tuple(_regex(r) for r in exclude),
                   discovery_period=_period(p["discovery_period"]))

    def url(self, port: int | None = None) -> str:
        """The URL a user pastes into Foxglove (Open connection -> Foxglove WebSocket)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port if port is None else port}"

    @property
    def loopback(self) -> bool:
        """Whether only this machine can connect."""
        if self.host == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return False

    def wanted(self, topic: str) -> bool:
        """Whether `topic` (fully qualified) is selected: in `topics` (or it is empty) and no
        `exclude` regex matches it whole."""
        if self.topics and topic not in self.topics:
            return False
        return not any(rx.fullmatch(topic) for rx in self.exclude)


def _host(value: object) -> str:
    if not isinstance(value, str) or not value:
        raise ValueError(f"host must be a non-empty string, got {value!r}")
    try:
        ipaddress.ip_address(value)
    except ValueError:
        if not _HOSTNAME.match(value):
            raise ValueError(f"host must be an IP address or a host name, got {value!r}") from None
    return value


def _port(value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 65535:
        raise ValueError(f"port must be an integer in 0..65535 (0: any free port), got {value!r}")
    return value


def _strings(name: str, value: object) -> list[str]:
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"{name} must be a list of strings, got {value!r}")
    return list(value)


def _topic(name: str) -> str:
    """Topic names as the graph reports them: fully qualified (a relative name is taken from
    the root, not from the bridge's namespace)."""
    name = name if name.startswith("/") else "/" + name
    if not re.fullmatch(r"(/[A-Za-z_~{}][A-Za-z0-9_{}]*)+", name):
        raise ValueError(f"topics: {name!r} is not a valid topic name")
    return name


def _regex(text: str) -> re.Pattern[str]:
    try:
        return re.compile(text)
    except re.error as exc:
        raise ValueError(f"exclude: {text!r} is not a regular expression: {exc}") from None


def _period(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not 0 < value <= MAX_DISCOVERY_PERIOD:
        raise ValueError(f"discovery_period must be in (0, {MAX_DISCOVERY_PERIOD:g}] s, "
                         f"got {value!r}")
    return float(value)


# -- types ---------------------------------------------------------------------------------
def schema(type_name: str) -> foxglove.Schema:
    """The channel schema of `type_name`: ros2msg, every nested definition concatenated.
    UnknownType if haptic_common.interfaces does not know it."""
    text, _hash = message_definition(type_name)
    return foxglove.Schema(name=type_name, encoding="ros2msg", data=text.encode())


# -- QoS -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class PublisherQos:
    """What of a publisher's QoS decides ours."""

    reliable: bool
    transient_local: bool


@dataclass(frozen=True)
class Plan:
    """A topic to bridge now, with the subscription's QoS."""

    topic: str
    type_name: str
    reliable: bool
    transient_local: bool


def subscription_qos(publishers: Sequence[PublisherQos]) -> tuple[bool, bool]:
    """(reliable, transient_local) that matches every publisher: a reliable subscription never
    matches a best-effort publisher and a transient-local one never matches a volatile one."""
    return (all(p.reliable for p in publishers),
            all(p.transient_local for p in publishers))


# -- channels ------------------------------------------------------------------------------
@dataclass
class Bridged:
    """One bridged topic: its channel, and what it replays to late subscribers."""

    plan: Plan
    channel: foxglove.Channel
    latched: deque[tuple[bytes, int]] = field(default_factory=lambda: deque(maxlen=LATCH_DEPTH))
    forwarded: int = 0


class _Listener(ServerListener):
    """Replays latched messages to a client that subscribes (called on the server's thread)."""

    def __init__(self, core: BridgeCore) -> None:
        self.core = core

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.core.replay(channel.id, client.id)


class BridgeCore:
    """Topic selection and one Foxglove channel per bridged topic, in its own foxglove Context
    (so two bridges, or a test, never share channels)."""

    def __init__(self, params: BridgeParams) -> None:
        self.params = params
        self.context = foxglove.Context()
        self.bridged: dict[str, Bridged] = {}
        self.skipped: dict[str, str] = {}  # topic -> why (warned once)
        self._by_channel: dict[int, Bridged] = {}
        self._lock = threading.Lock()
        self.server: WebSocketServer | None = None

    def start(self, name: str = "haptic-glance foxglove_bridge") -> int:
        """Start the WebSocket server; the port it listens on. BridgeStartError if it cannot."""
        try:
            self.server = foxglove.start_server(
                name=name, host=self.params.host, port=self.params.port, context=self.context,
                server_listener=_Listener(self))
        except RuntimeError as exc:
            raise BridgeStartError(f"cannot listen on {self.params.url()}: {exc}") from None
        return self.server.port

    def stop(self) -> None:
        if self.server is not None:
            self.server.stop()
            self.server = None

    def plan(self, graph: Iterable[tuple[str, Sequence[str]]],
             publishers: Callable[[str], Sequence[PublisherQos]]) -> tuple[list[Plan], list[str]]:
        """The topics of `graph` ((name, types) pairs) to bridge now, and warnings to log (each
        skipped topic once). Topics without a publisher wait: their QoS is not known yet."""
        plans, warnings = [], []
        for topic, types in graph:
            if topic in self.skipped or not self.params.wanted(topic):
                continue
            if topic in self.bridged:
                old = self.bridged[topic].plan.type_name
                if list(types) not in ([old], []):
                    warnings.append(self._skip(topic, f"now has type(s) {list(types)}, bridged "
                                                      f"as {old}: keeps the {old} channel"))
                continue
            if len(types) != 1:
                warnings.append(self._skip(topic, f"has several types {list(types)}"))
                continue
            why = self._unusable(types[0])
            if why:
                warnings.append(self._skip(topic, why))
                continue
            pubs = publishers(topic)
            if pubs:
                plans.append(Plan(topic, types[0], *subscription_qos(pubs)))
        return plans, warnings

    def _skip(self, topic: str, why: str) -> str:
        self.skipped[topic] = why
        return f"not bridging {topic}: {why}"

    @staticmethod
    def _unusable(type_name: str) -> str:
        try:
            message_class(type_name)
            message_definition(type_name)
        except (ValueError, UnknownType) as exc:
            return str(exc).strip("'\"")
        return ""

    def open(self, plan: Plan) -> Bridged:
        """Advertise the topic's channel (to every connected and later client)."""
        channel = foxglove.Channel(plan.topic, schema=schema(plan.type_name),
                                   message_encoding="cdr", context=self.context)
        bridged = Bridged(plan, channel)
        with self._lock:
            self.bridged[plan.topic] = bridged
            self._by_channel[channel.id()] = bridged
        return bridged

    def close(self, topic: str) -> None:
        """Unadvertise a topic's channel (a subscription that could not be made)."""
        with self._lock:
            bridged = self.bridged.pop(topic)
            self._by_channel.pop(bridged.channel.id(), None)
        bridged.channel.close()

    def forward(self, bridged: Bridged, data: bytes, log_time_ns: int) -> None:
        """Log one serialized message to its channel (and keep it if the topic latches)."""
        bridged.forwarded += 1
        if bridged.plan.transient_local:
            with self._lock:
                bridged.latched.append((data, log_time_ns))
        bridged.channel.log(data, log_time=log_time_ns)

    def replay(self, channel_id: int, client_id: int) -> None:
        """Send a latched topic's kept messages to one client that just subscribed."""
        with self._lock:
            bridged = self._by_channel.get(channel_id)
            kept = list(bridged.latched) if bridged is not None else []
        for data, log_time in kept:
            bridged.channel.log(data, log_time=log_time, sink_id=client_id)
