"""The recorder, reader and player as real processes, and the bags read by tools that are not ours.

The reading side of every check is rosbags' AnyReader or `mcap` + `mcap-ros2-support` (the
definitions embedded in the file), never the project's own decoding.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import pytest
import yaml
from haptic_bringup.processes import resolve_executable
from haptic_common.interfaces import generated_hashes
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

NODES = Path(__file__).resolve().parents[1] / "nodes"
COUNT = 150


def recorder_cmd(bag: Path, *args: str) -> list[str]:
    return [str(resolve_executable("haptic_bag", "bag_record")), "-o", str(bag), *args]


def read_all(bag: Path) -> dict[str, list]:
    """{topic: [decoded message, ...]} with rosbags (every message must decode)."""
    out: dict[str, list] = defaultdict(list)
    with AnyReader([bag]) as reader:
        for conn, _, data in reader.messages():
            out[conn.topic].append(reader.deserialize(data, conn.msgtype))
    return out


def read_mcap(files: list[Path]) -> dict[str, list]:
    """{topic: [decoded message, ...]} with mcap + mcap-ros2-support, from the files alone.

    Action topics (`pkg/action/X_FeedbackMessage`, ...) come back as raw bytes: mcap-ros2's
    msg parser (rosidl_adapter) rejects the underscore that rosidl puts in every generated
    action type name, whatever the definition says; rosbags and Foxglove decode them."""
    out: dict[str, list] = defaultdict(list)
    for path in files:
        with path.open("rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            decoder = DecoderFactory()
            for schema, channel, message in reader.iter_messages():
                if "/action/" in schema.name:
                    out[channel.topic].append(message.data)
                    continue
                decode = decoder.decoder_for(channel.message_encoding, schema)
                out[channel.topic].append(decode(message.data))
    return out


def wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)


def start_source(g, count: int = COUNT, rate: float = 200.0) -> None:
    g.start("bag_source", cmd=[sys.executable, str(NODES / "bag_source.py"), "--count",
                               str(count), "--rate", str(rate)])


def test_every_published_message_is_recorded_and_decodes_without_our_code(ros_graph, tmp_path):
    g, bag = ros_graph, tmp_path / "session"
    g.start("bag_recorder", cmd=recorder_cmd(bag, "/latched", "/joints", "/states",
                                             "--segment-seconds", "0.5"))
    start_source(g)
    wait_for(lambda: f"PUBLISHED {COUNT}" in g.log("bag_source"), 30, "the source to finish")
    time.sleep(0.5)  # the last messages in flight
    assert g.stop("bag_recorder") == 0, g.log("bag_recorder")

    data = read_all(bag)
    assert len(data["/joints"]) == COUNT and len(data["/states"]) == COUNT
    assert [m.position[0] for m in data["/joints"]] == [float(i) for i in range(COUNT)]
    assert [m.message for m in data["/states"]] == [f"state {i}" for i in range(COUNT)]
    assert [m.data for m in data["/latched"]] == ["latched hello"]

    files = sorted(bag.glob("*.mcap"))
    assert len(files) >= 2, "rotating segments"
    mcap = read_mcap(files)
    assert [m.glance_id for m in mcap["/states"]] == list(range(COUNT))
    assert [list(m.name) for m in mcap["/joints"]] == [["j1", "j2"]] * COUNT

    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == [f.name for f in files]
    assert info["message_count"] == 2 * COUNT + 1
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    qos = {name: t["topic_metadata"]["offered_qos_profiles"][0] for name, t in topics.items()}
    assert qos["/joints"]["reliability"] == "best_effort"
    assert qos["/states"]["reliability"] == "reliable"
    assert qos["/latched"]["durability"] == "transient_local"
    hashes = generated_hashes("haptic_msgs")
    assert topics["/states"]["topic_metadata"]["type_description_hash"] == \
        hashes["haptic_msgs/msg/GlanceState"]

    with files[0].open("rb") as f:  # the QoS also in the MCAP channel (ros2 bag on a bare .mcap)
        channels = make_reader(f).get_summary().channels.values()
        assert all("offered_qos_profiles" in c.metadata for c in channels)
        assert {c.message_encoding for c in channels} == {"cdr"}


def test_sigkill_leaves_every_closed_segment_readable_and_the_cut_one_named(ros_graph, tmp_path):
    g, bag = ros_graph, tmp_path / "killed"
    g.start("bag_recorder", cmd=recorder_cmd(bag, "/latched", "/joints", "/states",
                                             "--segment-seconds", "0.5"))
    start_source(g, count=0, rate=100.0)
    def listed() -> int:
        meta = bag / "metadata.yaml"
        text = meta.read_text() if meta.exists() else ""
        return len((yaml.safe_load(text) or {}).get("rosbag2_bagfile_information", {})
                   .get("relative_file_paths", []))

    wait_for(lambda: listed() >= 3, 30, "three closed segments")
    g.kill("bag_recorder")

    info = subprocess.run([str(resolve_executable("haptic_bag", "bag_info")), str(bag)],
                          capture_output=True, text=True, env=g.env, timeout=60)
    assert info.returncode == 1, info.stdout + info.stderr  # 1: complete segments, one cut
    assert "is cut" in info.stdout and ".active" not in info.stdout.split("WARNING")[0]
    data = read_all(bag)
    ids = [m.glance_id for m in data["/states"]]
    assert len(ids) >= 50 and ids == list(range(ids[0], ids[0] + len(ids)))  # no gap
    listed_files = [bag / f for f in yaml.safe_load((bag / "metadata.yaml").read_text())
                    ["rosbag2_bagfile_information"]["relative_file_paths"]]
    assert len(read_mcap(listed_files)["/states"]) == len(ids)


def test_sigint_mid_stream_gives_a_complete_bag(ros_graph, tmp_path):
    g, bag = ros_graph, tmp_path / "stopped"
    proc = g.start("bag_recorder", cmd=recorder_cmd(bag, "--segment-seconds", "60"))
    start_source(g, count=0, rate=100.0)
    time.sleep(3.0)  # mid-stream, one open segment
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=20) == 0, g.log("bag_recorder")
    assert "wrote" in g.log("bag_recorder")
    data = read_all(bag)
    assert len(data["/states"]) > 50 and data["/latched"][0].data == "latched hello"
    assert not list(bag.glob("*.active"))


def test_the_player_reproduces_a_recording_content_and_order(ros_graph, tmp_path):
    g, first, replay = ros_graph, tmp_path / "first", tmp_path / "replay"
    g.start("bag_recorder", cmd=recorder_cmd(first, "/latched", "/joints", "/states"))
    start_source(g)
    wait_for(lambda: f"PUBLISHED {COUNT}" in g.log("bag_source"), 30, "the source to finish")
    time.sleep(0.5)
    g.stop("bag_recorder")
    g.stop("bag_source")

    g.start("replay_recorder", cmd=recorder_cmd(replay, "/latched", "/joints", "/states"))
    g.start("bag_player", cmd=[str(resolve_executable("haptic_bag", "bag_play")), str(first),
                               "--rate", "2", "--wait-subscribers", "20"])
    wait_for(lambda: "bag_play: published" in g.log("bag_player"), 40, "the player to finish")
    assert f"published {2 * COUNT + 1} messages" in g.log("bag_player")
    time.sleep(0.5)
    g.stop("replay_recorder")

    def raw(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
        out: dict[str, list] = defaultdict(list)
        with AnyReader([bag]) as reader:
            for conn, stamp, data in reader.messages():
                out[conn.topic].append((stamp, bytes(data)))
        return out

    a, b = raw(first), raw(replay)
    for topic in ("/states", "/joints", "/latched"):
        assert [d for _, d in b[topic]] == [d for _, d in a[topic]], topic
    # the timing: twice as fast, so the replay spans about half the original
    span = (a["/states"][-1][0] - a["/states"][0][0]) / 1e9
    replay_span = (b["/states"][-1][0] - b["/states"][0][0]) / 1e9
    assert replay_span == pytest.approx(span / 2, rel=0.25)
