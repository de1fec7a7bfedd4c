"""The Foxglove bridge: parameters and topic selection (plain), latched replay over a real
WebSocket (no ROS), and the real node forwarding the mock driver's CDR to a Foxglove-protocol
client, decoded both by rclpy and by mcap_ros2 from the advertised schema alone."""

from __future__ import annotations

import json
import math
import re
import socket
import struct
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
import yaml
from haptic_bringup.graph_spec import share_dir
from haptic_common.interfaces import UnknownType, message_class
from haptic_description.robot import default_robot
from haptic_viz.foxglove_bridge import (
    DEFAULTS,
    SUBPROTOCOL,
    BridgeCore,
    BridgeParams,
    Plan,
    PublisherQos,
    subscription_qos,
)
from mcap_ros2._dynamic import generate_dynamic
from websockets.sync.client import ClientConnection, connect

MESSAGE_DATA = 0x01  # server -> client binary opcode: u32 subscription id, u64 log time, payload
BEST_EFFORT, RELIABLE, LATCHED = (PublisherQos(False, False), PublisherQos(True, False),
                                  PublisherQos(True, True))


# -- plain ---------------------------------------------------------------------------------
def test_the_yaml_restates_the_code_defaults() -> None:
    path = share_dir("haptic_viz") / "config/foxglove_bridge.yaml"
    assert yaml.safe_load(path.read_text())["foxglove_bridge"]["ros__parameters"] == DEFAULTS
    p = BridgeParams.from_dict(DEFAULTS)
    assert (p.host, p.port, p.loopback, p.url()) == ("127.0.0.1", 8765, True,
                                                      "ws://127.0.0.1:8765")


@pytest.mark.parametrize(("override", "message"), [
    ({"port": 70000}, "port must be an integer in 0..65535"),
    ({"port": -1}, "port must be"),
    ({"port": True}, "port must be"),
    ({"host": ""}, "host must be a non-empty string"),
    ({"host": "local host"}, "host must be an IP address or a host name"),
    ({"exclude": ["("]}, "exclude: '(' is not a regular expression"),
    ({"topics": ["/ok", "bad name"]}, "topics: '/bad name' is not a valid topic name"),
    ({"topics": "/joint_states"}, "topics must be a list of strings"),
    ({"discovery_period": 0.0}, "discovery_period must be in"),
    ({"discovery_period": math.nan}, "discovery_period must be in"),
    ({"dicovery_period": 1.0}, "unknown parameters"),
])
def test_bad_parameters_are_refused(override: dict, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        BridgeParams.from_dict({**DEFAULTS, **override})


def test_topic_selection_and_urls() -> None:
    p = BridgeParams.from_dict({"topics": ["joint_states", "/tactile/image"],
                                "exclude": ["/tactile/.*"]})
    assert p.topics == ("/joint_states", "/tactile/image")  # relative: from the root
    assert p.wanted("/joint_states") and not p.wanted("/tactile/image")
    assert not p.wanted("/ft_sensor/wrench")  # not listed
    every = BridgeParams.from_dict({"exclude": ["/rosout"], "topics": None})  # None: YAML []
    assert every.wanted("/rosout_agg") and not every.wanted("/rosout")  # a full match
    assert BridgeParams.from_dict({"host": "::1"}).url(9) == "ws://[::1]:9"
    assert not BridgeParams.from_dict({"host": "0.0.0.0"}).loopback


def test_the_subscription_matches_every_publisher() -> None:
    assert subscription_qos([RELIABLE, RELIABLE]) == (True, False)
    assert subscription_qos([RELIABLE, BEST_EFFORT]) == (False, False)
    assert subscription_qos([LATCHED]) == (True, True)
    assert subscription_qos([LATCHED, RELIABLE]) == (True, False)  # volatile one: not latched


def test_message_classes_come_from_type_names() -> None:
    from haptic_msgs.action import ExecuteGlance
    from sensor_msgs.msg import JointState

    assert message_class("sensor_msgs/msg/JointState") is JointState
    assert message_class("haptic_msgs/action/ExecuteGlance_FeedbackMessage") \
        is ExecuteGlance.Impl.FeedbackMessage
    with pytest.raises(UnknownType, match="no Python message class"):
        message_class("no_such_pkg/msg/Thing")


def test_planning_waits_for_publishers_and_skips_unknown_types_once() -> None:
    core = BridgeCore(BridgeParams.from_dict({"exclude": ["/parameter_events"]}))
    pubs = {"/joint_states": [BEST_EFFORT], "/tf_static": [LATCHED], "/odd": [RELIABLE],
            "/two": [RELIABLE], "/parameter_events": [RELIABLE]}
    graph = [("/joint_states", ["sensor_msgs/msg/JointState"]),
             ("/tf_static", ["tf2_msgs/msg/TFMessage"]),
             ("/joint_impedance_command", ["haptic_msgs/msg/JointImpedanceCommand"]),  # no pub
             ("/odd", ["no_such_pkg/msg/Thing"]),
             ("/two", ["std_msgs/msg/String", "std_msgs/msg/Int32"]),
             ("/parameter_events", ["rcl_interfaces/msg/ParameterEvent"])]
    plans, warnings = core.plan(graph, lambda t: pubs.get(t, []))
    assert plans == [Plan("/joint_states", "sensor_msgs/msg/JointState", False, False),
                     Plan("/tf_static", "tf2_msgs/msg/TFMessage", True, True)]
    assert len(warnings) == 2 and "not bridging /odd" in warnings[0] \
        and "several types" in warnings[1]
    for plan in plans:
        core.open(plan)
    channel = core.bridged["/tf_static"].channel
    assert channel.schema().name == "tf2_msgs/msg/TFMessage" and channel.message_encoding == "cdr"
    assert b"MSG: geometry_msgs/TransformStamped" in channel.schema().data
    pubs["/joint_impedance_command"] = [RELIABLE]  # its publisher appeared
    graph[0] = ("/joint_states", ["std_msgs/msg/String"])  # another type on a bridged topic
    plans, warnings = core.plan(graph, lambda t: pubs.get(t, []))
    assert [p.topic for p in plans] == ["/joint_impedance_command"]
    assert warnings == ["not bridging /joint_states: now has type(s) ['std_msgs/msg/String'], "
                        "bridged as sensor_msgs/msg/JointState: keeps the "
                        "sensor_msgs/msg/JointState channel"]
    assert core.plan(graph, lambda t: pubs.get(t, []))[1] == []  # warned once


# -- a Foxglove WebSocket client -----------------------------------------------------------
@contextmanager
def client(port: int) -> Iterator[ClientConnection]:
    with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=10,
                 max_size=None) as ws:
        hello = json.loads(ws.recv(timeout=10))
        assert hello["op"] == "serverInfo", hello
        yield ws


def advertised(ws: ClientConnection, topics: set[str], timeout: float) -> dict[str, dict]:
    """Read `advertise` ops until every topic in `topics` is advertised: {topic: channel}."""
    channels: dict[str, dict] = {}
    deadline = time.monotonic() + timeout
    while not topics <= set(channels):
        left = deadline - time.monotonic()
        assert left > 0, f"not advertised in {timeout} s: {sorted(topics - set(channels))}"
        frame = ws.recv(timeout=left)
        if isinstance(frame, str) and json.loads(frame)["op"] == "advertise":
            channels.update({c["topic"]: c for c in json.loads(frame)["channels"]})
    return channels


def subscribe(ws: ClientConnection, channels: dict[str, dict]) -> dict[int, dict]:
    """Subscribe to `channels`; {subscription id: channel}."""
    subs = {i: c for i, c in enumerate(channels.values(), start=1)}
    send_subscribe(ws, subs)
    return subs


def send_subscribe(ws: ClientConnection, subs: dict[int, dict]) -> None:
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
        {"id": i, "channelId": c["id"]} for i, c in subs.items()]}))


def receive(ws: ClientConnection, subs: dict[int, dict], counts: dict[str, int],
            timeout: float) -> dict[str, list[tuple[int, bytes]]]:
    """Message-data frames until each topic of `counts` has that many: {topic: [(log time,
    payload)]}.

    A subscription the server answers "Unknown channel ID" is sent again, as a client should:
    foxglove-sdk 0.30.3 advertises a new channel to a connected client a moment before it
    accepts subscriptions to it (seen in ~1 of 4 runs when the client subscribes at once)."""
    got: dict[str, list[tuple[int, bytes]]] = {c["topic"]: [] for c in subs.values()}
    deadline = time.monotonic() + timeout
    while any(len(got[t]) < n for t, n in counts.items()):
        left = deadline - time.monotonic()
        assert left > 0, f"in {timeout} s got only {({t: len(v) for t, v in got.items()})}"
        frame = ws.recv(timeout=left)
        if isinstance(frame, bytes):
            assert frame[0] == MESSAGE_DATA
            sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
            got[subs[sub_id]["topic"]].append((log_time, frame[13:]))
        elif m := re.fullmatch(r"Unknown channel ID: (\d+)", json.loads(frame).get("message", "")):
            time.sleep(0.01)  # the server is a step behind its own advertise
            send_subscribe(ws, {i: c for i, c in subs.items() if c["id"] == int(m.group(1))})
    return got


def test_latched_messages_are_replayed_to_each_late_subscriber() -> None:
    """No ROS: the core, a real server, two clients that subscribe after the message went."""
    core = BridgeCore(BridgeParams.from_dict({"port": 0}))
    port = core.start()
    try:
        latched = core.open(Plan("/robot_description", "std_msgs/msg/String", True, True))
        volatile = core.open(Plan("/chatter", "std_msgs/msg/String", True, False))
        core.forward(latched, b"\x00\x01\x00\x00\x05\x00\x00\x00urdf\x00", 42)
        core.forward(volatile, b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00", 43)  # no one listens
        for _ in range(2):
            with client(port) as ws:
                channels = advertised(ws, {"/robot_description", "/chatter"}, 5)
                subs = subscribe(ws, channels)
                got = receive(ws, subs, {"/robot_description": 1}, 5)
                assert got["/robot_description"] == [(42, latched.latched[0][0])]
                assert got["/chatter"] == []
    finally:
        core.stop()


# -- the node ------------------------------------------------------------------------------
def bridge_port(g, timeout: float = 20.0) -> int:
    found: list[int] = []

    def logged() -> bool:
        m = re.search(r"Foxglove WebSocket server at ws://127\.0\.0\.1:(\d+)", g.log("bridge"))
        found.extend([int(m.group(1))] if m else [])
        return bool(found)

    g.spin_until(logged, timeout, "the bridge's URL in its log")
    return found[0]


def start_bridge(g, **parameters: object):
    return g.start("bridge", "haptic_viz", "foxglove_bridge",
                   params=[share_dir("haptic_viz") / "config/foxglove_bridge.yaml"],
                   parameters={"port": 0, "discovery_period": 0.2, **parameters})


def test_the_bridge_forwards_the_graph_to_a_foxglove_client(ros_graph) -> None:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Image, JointState
    from std_msgs.msg import String

    g = ros_graph
    robot = default_robot()
    g.start("mock_driver", "haptic_drivers", "mock_driver",
            params=[share_dir("haptic_drivers") / "config/mock_driver.yaml"],
            parameters={"lockstep": False})  # free-running: 125 Hz without a controller
    latch = g.node.create_publisher(String, "/viz_test/latched", QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    latch.publish(String(data="published before the bridge started"))
    start_bridge(g, exclude=["/ft_sensor/.*"])
    port = bridge_port(g)
    wanted = {"/joint_states", "/tactile/image", "/viz_test/latched"}
    with client(port) as ws:
        channels = advertised(ws, wanted, 20)
        for c in channels.values():
            assert (c["encoding"], c["schemaEncoding"]) == ("cdr", "ros2msg"), c
        assert channels["/joint_states"]["schemaName"] == "sensor_msgs/msg/JointState"
        assert "/ft_sensor/wrench" not in channels  # excluded
        subs = subscribe(ws, {t: channels[t] for t in wanted})
        t0 = time.time_ns()
        got = receive(ws, subs, {"/joint_states": 50, "/tactile/image": 5,
                                 "/viz_test/latched": 1}, 20)
        elapsed = (time.time_ns() - t0) / 1e9

    js = got["/joint_states"]
    times = [t for t, _ in js]
    assert times == sorted(times) and abs(times[-1] - time.time_ns()) < 5e9  # receive time, ns
    assert len(js) / elapsed > 20, f"{len(js)} joint states in {elapsed:.2f} s"  # mock: 125 Hz
    decode = generate_dynamic("sensor_msgs/msg/JointState",
                              channels["/joint_states"]["schema"])["sensor_msgs/msg/JointState"]
    for _, payload in js[-3:]:
        ros, dyn = deserialize_message(payload, JointState), decode(payload)
        assert tuple(ros.name) == tuple(dyn.name) == robot.joints  # the 7 of robot.yaml
        assert list(ros.position) == list(dyn.position)
        assert max(abs(a - b) for a, b in zip(ros.position, robot.home, strict=True)) < 1e-3
        assert dyn.header.frame_id == ros.header.frame_id
    image = generate_dynamic("sensor_msgs/msg/Image", channels["/tactile/image"]["schema"])[
        "sensor_msgs/msg/Image"](got["/tactile/image"][-1][1])
    ros_image = deserialize_message(got["/tactile/image"][-1][1], Image)
    assert (image.height, image.width) == (ros_image.height, ros_image.width) == (16, 16)
    assert bytes(image.data) == bytes(ros_image.data)
    note = deserialize_message(got["/viz_test/latched"][0][1], String)
    assert note.data == "published before the bridge started"  # transient-local subscription

    with client(port) as late:  # a second client, long after: the bridge replays the latch
        channels = advertised(late, {"/viz_test/latched"}, 5)
        subs = subscribe(late, {"/viz_test/latched": channels["/viz_test/latched"]})
        got = receive(late, subs, {"/viz_test/latched": 1}, 5)
        assert deserialize_message(got["/viz_test/latched"][0][1], String).data == note.data
    assert g.stop("bridge") == 0
    assert "bridging /joint_states (sensor_msgs/msg/JointState, best effort)" in g.log("bridge")
    assert "bridging /ft_sensor" not in g.log("bridge")
    assert re.search(r"stopped; messages received per topic: .*/joint_states [1-9]",
                     g.log("bridge"))


def busy_port() -> socket.socket:
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen()
    return sock


@pytest.mark.parametrize("case", ["port", "regex", "in use"])
def test_a_bad_parameter_exits_non_zero_before_listening(ros_graph, case: str) -> None:
    g = ros_graph
    with busy_port() as taken:
        bad, message = {
            "port": ({"port": 70000}, "port must be an integer in 0..65535"),
            "regex": ({"exclude": ["/ok", "(["]}, "exclude: '([' is not a regular expression"),
            "in use": ({"port": taken.getsockname()[1]}, "Address already in use"),
        }[case]
        proc = start_bridge(g, **bad)
        assert proc.wait(timeout=20) == 2
    log = g.log("bridge")
    assert "foxglove_bridge: error: " in log and message in log, log
    assert "Foxglove WebSocket server at" not in log
