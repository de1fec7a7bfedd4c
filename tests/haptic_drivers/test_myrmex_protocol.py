"""Myrmex V2 serial protocol: hand-built bytes in, frames and counts out; command bytes."""

from __future__ import annotations

import struct
from functools import reduce

import numpy as np
import pytest
from haptic_drivers import myrmex_protocol as mp


def xor(data: bytes) -> int:
    return reduce(lambda a, b: a ^ b, data, 0)


def hand_frame(did: int = 1, timestamp: int = 0x01020304, values=None, channels=None) -> bytes:
    """A data frame built byte by byte, independent of encode_frame."""
    values = list(range(0, 4096, 16)) if values is None else list(values)
    channels = [k % 16 for k in range(256)] if channels is None else list(channels)
    out = bytearray([0xF0, 0xC4, did]) + struct.pack("<I", timestamp)
    for v, c in zip(values, channels, strict=True):
        word = (c << 12) | v
        out += bytes([word & 0xFF, word >> 8])
    out.append(xor(bytes(out)))
    return bytes(out)


VALUES = np.arange(0, 4096, 16)  # 256 distinct 12-bit values


def test_frame_layout_and_encode_frame_agree_with_hand_built_bytes() -> None:
    frame = hand_frame()
    assert len(frame) == mp.FRAME_LEN == 520
    assert frame[:3] == b"\xf0\xc4\x01" and frame[3:7] == b"\x04\x03\x02\x01"
    assert frame[7:9] == bytes([0x00, 0x00]) and frame[9:11] == bytes([0x10, 0x10])
    assert mp.encode_frame(1, 0x01020304, VALUES, np.arange(256) % 16) == frame
    assert mp.checksum(frame[:-1]) == frame[-1]


def test_decoder_masks_the_channel_bits_and_keeps_the_timestamp() -> None:
    dec = mp.FrameDecoder()
    (frame,) = dec.feed(hand_frame(channels=[15] * 256))
    assert frame.device_id == 1 and frame.timestamp == 0x01020304
    assert frame.values.shape == (16, 16) and frame.values.dtype == np.uint16
    assert np.array_equal(frame.values.ravel(), VALUES)  # 0xF000 | v -> v
    assert frame.values.max() <= 4095
    assert dec.stats() == {"frames": 1, "checksum_errors": 0, "garbage_bytes": 0,
                           "unknown_ids": 0}


def test_decoder_takes_any_chunking() -> None:
    stream = hand_frame(timestamp=1) + hand_frame(timestamp=2) + hand_frame(timestamp=3)
    dec = mp.FrameDecoder()
    frames = []
    for i in range(0, len(stream), 7):  # 7-byte reads split headers and values
        frames += dec.feed(stream[i:i + 7])
    assert [f.timestamp for f in frames] == [1, 2, 3]
    assert dec.garbage_bytes == 0
    dec2 = mp.FrameDecoder()
    assert [f.timestamp for f in dec2.feed(stream)] == [1, 2, 3]


def test_header_split_after_its_first_byte_is_kept() -> None:
    frame = hand_frame()
    dec = mp.FrameDecoder()
    assert dec.feed(b"\x11\x22" + frame[:1]) == []
    assert dec.garbage_bytes == 2  # the 0xF0 waits for the next chunk
    assert len(dec.feed(frame[1:])) == 1


def test_resync_after_garbage_and_a_mid_frame_start() -> None:
    a, b = hand_frame(timestamp=10), hand_frame(timestamp=11)
    garbage = bytes([0x55, 0xAA, 0xF0, 0x01, 0xC4]) * 3  # lone F0s and C4s: no header
    dec = mp.FrameDecoder()
    frames = dec.feed(a[300:] + garbage + b)  # opened mid-frame, then garbage
    assert [f.timestamp for f in frames] == [11]
    assert dec.garbage_bytes == len(a) - 300 + len(garbage)
    assert dec.checksum_errors == 0


def test_false_header_inside_a_partial_frame_costs_one_checksum_error() -> None:
    values = VALUES.copy()
    # values whose bytes read F0 C4 01 ...: value 0x4F0 on channel 12, then low byte 0x01
    values[100], values[101] = 0x4F0, 0x001
    channels = [12 if k == 100 else 0 for k in range(256)]
    a = hand_frame(timestamp=20, values=values, channels=channels)
    assert a.count(b"\xf0\xc4\x01") == 2
    b, c = hand_frame(timestamp=21), hand_frame(timestamp=22)
    dec = mp.FrameDecoder()
    start = 7 + 2 * 100  # the driver opens right at the false header
    frames = dec.feed(a[start:] + b + c)
    assert [f.timestamp for f in frames] == [21, 22]
    assert dec.checksum_errors == 1
    assert dec.garbage_bytes == len(a) - start


def test_checksum_failure_is_dropped_counted_and_the_next_frame_decodes() -> None:
    bad = bytearray(hand_frame(timestamp=30))
    bad[200] ^= 0x01  # one flipped bit in a value
    dec = mp.FrameDecoder()
    frames = dec.feed(bytes(bad) + hand_frame(timestamp=31))
    assert [f.timestamp for f in frames] == [31]
    assert dec.checksum_errors == 1 and dec.frames == 1
    assert dec.garbage_bytes == mp.FRAME_LEN


def test_other_ids_are_skipped_and_counted() -> None:
    other = hand_frame(did=2)
    dec = mp.FrameDecoder(device_id=1)
    frames = dec.feed(other + hand_frame(timestamp=5))
    assert [f.timestamp for f in frames] == [5]
    assert dec.unknown_ids >= 1 and dec.garbage_bytes == len(other)
    dec2 = mp.FrameDecoder(device_id=2)
    assert len(dec2.feed(other)) == 1


def test_lut_puts_wire_value_k_at_row_major_index_lut_k() -> None:
    lut = np.random.default_rng(3).permutation(256)
    (frame,) = mp.FrameDecoder(lut=lut).feed(hand_frame())
    flat = frame.values.ravel()
    for k in (0, 1, 17, 255):
        assert flat[lut[k]] == VALUES[k]
    inverse_wire = flat[lut]  # what an emulator with the same LUT would send
    assert np.array_equal(inverse_wire, VALUES)


def test_lut_files_and_validation(tmp_path) -> None:
    assert np.array_equal(mp.load_lut("identity"), np.arange(256))
    rev = np.arange(256)[::-1]
    path = tmp_path / "lut.txt"
    path.write_text("# reversed\n" + "\n".join(", ".join(map(str, rev[i:i + 16]))
                                              for i in range(0, 256, 16)))
    assert np.array_equal(mp.load_lut(str(path)), rev)
    dup = tmp_path / "dup.txt"
    dup.write_text(" ".join(["0"] * 256))
    with pytest.raises(ValueError, match="permutation"):
        mp.load_lut(str(dup))
    short = tmp_path / "short.txt"
    short.write_text("0 1 2")
    with pytest.raises(ValueError, match="256"):
        mp.load_lut(str(short))
    with pytest.raises(ValueError, match="identity"):
        mp.load_lut("/nonexistent/lut.txt")
    with pytest.raises(ValueError, match="permutation"):
        mp.FrameDecoder(lut=np.zeros(256, dtype=int))


def test_command_bytes_match_the_public_driver() -> None:
    assert mp.stop_command() == bytes.fromhex("F0C4000034")
    assert mp.start_command() == bytes.fromhex("F0C400F1C5")
    assert mp.config_request() == bytes.fromhex("F0C400C0F4")
    period = mp.period_command(1, 8000)  # 80 units of 100 us
    assert period[:8] == bytes([0xF0, 0xC4, 0x01, 0xD0, 0x02, 0x00, 80, 0x00])
    assert period[8] == xor(period[:8]) and len(period) == 9


@pytest.mark.parametrize("period_us", [0, 50, 8050, 65536 * 100, 1.5, True])
def test_bad_periods_are_refused(period_us) -> None:
    with pytest.raises(ValueError, match="period_us"):
        mp.period_command(1, period_us)


def test_config_reply_and_device_errors_are_queued_not_frames() -> None:
    reply = mp.encode_config_reply(0x01, [(0x1616, 512)])
    assert reply[:7] == bytes([0xF0, 0xC4, 0x00, 0x01, 0x01, 0x01, 0x16])
    err = mp.encode_error(mp.ERR_UNKNOWN_COMMAND)
    text_err = mp.encode_error(0, b"overheat")
    dec = mp.FrameDecoder()
    frames = dec.feed(reply + hand_frame(timestamp=7) + err + text_err)
    assert [f.timestamp for f in frames] == [7]
    assert dec.take_replies() == [mp.ConfigReply(1, 1, ((0x1616, 512),)),
                                  mp.DeviceError(mp.ERR_UNKNOWN_COMMAND),
                                  mp.DeviceError(8, "overheat")]
    assert dec.take_replies() == [] and dec.garbage_bytes == 0


def test_command_decoder_reads_what_the_driver_sends() -> None:
    stream = (b"\x00\x13" + mp.stop_command() + mp.period_command(1, 10000)
              + b"\xf0\xc4\x00\xf1\x00"  # a start with a bad checksum
              + mp.start_command())
    dec = mp.CommandDecoder()
    cmds = []
    for i in range(0, len(stream), 3):
        cmds += dec.feed(stream[i:i + 3])
    assert [(c.destination, c.command, c.data) for c in cmds] == [
        (0, mp.CMD_STOP, b""), (1, mp.CMD_PERIOD, bytes([100, 0])), (0, mp.CMD_START, b"")]
    assert dec.checksum_errors == 1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"values256": np.full(255, 1)}, "256"),
     ({"values256": np.full(256, 4096)}, "12-bit"),
     ({"values256": np.full(256, 1), "channels": np.full(256, 16)}, "channels"),
     ({"values256": np.full(256, 1), "device_id": 256}, "device_id")],
)
def test_encode_frame_refuses_bad_input(kwargs, match) -> None:
    args = {"device_id": 1, "timestamp": 0, **kwargs}
    with pytest.raises(ValueError, match=match):
        mp.encode_frame(**args)
