"""The plain parts of haptic_bag (no processes): writer, reader, selection, player, export."""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from haptic_bag.bag_reader import BagError, summarize
from haptic_bag.bag_writer import BagExists, SegmentedBagWriter, TopicSpec
from haptic_bag.export import glances_from_states, image_array
from haptic_bag.info import main as bag_info
from haptic_bag.player import Player, PlayOptions
from haptic_bag.recorder import TopicFilter
from haptic_common.interfaces import UnknownType, check_hashes, message_definition
from haptic_common.qos import from_bag_qos, to_bag_qos
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

STORE = get_typestore(Stores.ROS2_JAZZY)
S = 1_000_000_000


def string_spec(topic: str = "/chat") -> TopicSpec:
    text, rihs = message_definition("std_msgs/msg/String")
    return TopicSpec(topic, "std_msgs/msg/String", text, rihs,
                     (to_bag_qos(QoSProfile(depth=10)),))


def cdr(text: str) -> bytes:
    return bytes(STORE.serialize_cdr(STORE.types["std_msgs/msg/String"](data=text),
                                     "std_msgs/msg/String"))


def write(path: Path, stamps_s: list[float], close: bool = True) -> SegmentedBagWriter:
    w = SegmentedBagWriter(path, segment_s=1.0)
    w.add_topic(string_spec())
    for i, t in enumerate(stamps_s):
        w.write("/chat", int((100 + t) * S), cdr(f"m{i}"))
    if close:
        w.close()
    return w


def texts(path: Path) -> list[str]:
    with AnyReader([path]) as r:
        return [r.deserialize(d, c.msgtype).data for c, _, d in r.messages()]


def test_segments_rotate_on_time_and_the_bag_reads_back_in_order(tmp_path: Path) -> None:
    w = write(tmp_path / "b", [0.0, 0.5, 1.2, 2.5, 2.6])
    assert [s.message_count for s in w.closed] == [2, 1, 2]
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == \
        ["b_0.mcap", "b_1.mcap", "b_2.mcap", "metadata.yaml"]
    assert texts(tmp_path / "b") == ["m0", "m1", "m2", "m3", "m4"]
    s = summarize(tmp_path / "b")
    assert s.message_count == 5 and s.duration_s == pytest.approx(2.6) and not s.cut


def test_a_bag_is_never_overwritten(tmp_path: Path) -> None:
    write(tmp_path / "b", [0.0])
    before = sorted((tmp_path / "b").iterdir())
    with pytest.raises(BagExists, match="never overwritten"):
        SegmentedBagWriter(tmp_path / "b")
    assert sorted((tmp_path / "b").iterdir()) == before and texts(tmp_path / "b") == ["m0"]


def test_an_empty_recording_is_still_a_valid_bag(tmp_path: Path) -> None:
    SegmentedBagWriter(tmp_path / "e").close()
    assert summarize(tmp_path / "e").message_count == 0


def test_an_unclosed_segment_is_named_and_the_closed_ones_read(tmp_path: Path, capsys) -> None:
    write(tmp_path / "k", [0.0, 0.1, 1.5, 1.6, 1.7], close=False)  # as if SIGKILLed
    assert texts(tmp_path / "k") == ["m0", "m1"]
    cut = summarize(tmp_path / "k").cut
    assert len(cut) == 1 and cut[0].path.parent.name == "k_1.active"
    assert bag_info([str(tmp_path / "k")]) == 1
    assert "k_1.active.mcap is cut" in capsys.readouterr().out


def test_what_is_not_a_bag_is_a_clear_error(tmp_path: Path, capsys) -> None:
    (tmp_path / "plain").mkdir()
    with pytest.raises(BagError, match=r"no metadata\.yaml"):
        summarize(tmp_path / "plain")
    assert bag_info([str(tmp_path / "missing")]) == 2
    assert "no such bag" in capsys.readouterr().err


def test_writer_refuses_unknown_topics_and_duplicates(tmp_path: Path) -> None:
    w = SegmentedBagWriter(tmp_path / "w")
    w.add_topic(string_spec())
    with pytest.raises(ValueError, match="already"):
        w.add_topic(string_spec())
    with pytest.raises(KeyError, match="/other"):
        w.write("/other", 1, cdr("x"))
    with pytest.raises(ValueError, match="segment_s"):
        SegmentedBagWriter(tmp_path / "z", segment_s=0)


def test_topic_selection() -> None:
    every = TopicFilter(exclude=("^/tactile/",))
    assert every.accepts("/joint_states") and not every.accepts("/tactile/image")
    named = TopicFilter(topics=("/a", "/b"), regex="b")
    assert named.accepts("/b") and not named.accepts("/a") and not named.accepts("/c")
    with pytest.raises(ValueError, match="absolute"):
        TopicFilter(topics=("relative",))
    with pytest.raises(ValueError, match="regex"):
        TopicFilter(regex="(")


def test_qos_round_trip_keeps_what_matters_for_latching() -> None:
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    back = from_bag_qos([to_bag_qos(latched)])
    assert back.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert back.reliability == ReliabilityPolicy.RELIABLE
    mixed = from_bag_qos([to_bag_qos(latched), to_bag_qos(qos_profile_sensor_data)])
    assert mixed.reliability == ReliabilityPolicy.BEST_EFFORT
    assert mixed.durability == DurabilityPolicy.VOLATILE


def test_definitions_and_hashes_match_rosidl_and_unknown_types_are_named() -> None:
    assert check_hashes() == {}
    with pytest.raises(UnknownType, match="nope/msg/Thing"):
        message_definition("nope/msg/Thing")


class FakeTime:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += dt


def play(options: PlayOptions, msgs, stop=lambda: False):
    clock, out, ticks = FakeTime(), [], []
    player = Player(lambda: iter(msgs), msgs[0][1], lambda topic, data:
                    out.append((round(clock.t, 6), topic, data)), options, clock.now,
                    clock.sleep, ticks.append)
    player.run(stop)
    return out, ticks


MSGS = [("/a", 10 * S, b"0"), ("/b", 11 * S, b"1"), ("/a", 13 * S, b"2")]


def test_the_player_keeps_the_spacing_at_the_rate_and_offset() -> None:
    out, _ = play(PlayOptions(), MSGS)
    assert out == [(0.0, "/a", b"0"), (1.0, "/b", b"1"), (3.0, "/a", b"2")]
    out, _ = play(PlayOptions(rate=2.0), MSGS)
    assert [t for t, _, _ in out] == [0.0, 0.5, 1.5]
    out, _ = play(PlayOptions(start_offset=1.0), MSGS)
    assert out == [(0.0, "/b", b"1"), (2.0, "/a", b"2")]


def test_the_player_loops_until_stopped_and_publishes_the_bag_clock() -> None:
    played: list = []

    def stop() -> bool:
        return len(played) > 7

    clock, ticks = FakeTime(), []
    player = Player(lambda: iter(MSGS), 10 * S, lambda t, d: played.append(d),
                    PlayOptions(loop=True, clock_hz=10.0), clock.now, clock.sleep, ticks.append)
    player.run(stop)
    assert played[:6] == [b"0", b"1", b"2"] * 2
    assert ticks[0] == 10 * S and all(b > a for a, b in pairwise(ticks[:10]))
    assert len(ticks) >= 25  # ~10 Hz over the 3 s of each pass


def test_bad_play_options_are_refused() -> None:
    for bad in ({"rate": 0}, {"start_offset": -1}, {"clock_hz": -5}):
        with pytest.raises(ValueError):
            PlayOptions(**bad)


def test_glances_are_reassembled_from_their_state_transitions() -> None:
    def state(gid, st, outcome=255, msg=""):
        return SimpleNamespace(glance_id=gid, zone="zone_1", x=0.5, phi=-0.1, state=st,
                               outcome=outcome, message=msg)

    states = [(1, state(1, 1)), (2, state(1, 2)), (3, state(1, 3)), (4, state(1, 4, 0, "ok")),
              (5, state(2, 1)), (9, state(2, 5, 7, "driver lost"))]
    g1, g2 = glances_from_states(states)
    assert (g1.outcome, g1.states, g1.end_ns - g1.start_ns) == \
        ("SUCCESS", ["TO_POS", "GO_DOWN", "GO_UP", "DONE"], 3)
    assert (g2.outcome, g2.state, g2.message) == ("ERROR", "FAILED", "driver lost")


def test_tactile_images_export_as_arrays() -> None:
    img = np.linspace(0, 1, 256, dtype="<f4").reshape(16, 16)
    msg = SimpleNamespace(data=np.frombuffer(img.tobytes(), np.uint8), encoding="32FC1",
                          is_bigendian=False, height=16, width=16)
    assert np.array_equal(image_array(msg), img)
    with pytest.raises(ValueError, match="encoding"):
        image_array(SimpleNamespace(**{**vars(msg), "encoding": "rgb8"}))
