"""FRI 1.x layouts against a table written by hand from the public header (Stanford FRI library
`FRICommunication.h`, the layout in the hardware-protocols notes): sizes, every field's byte
offset, type and count. The table is not computed from fri_packets, so a layout slip there
cannot hide behind an emulator that speaks the same slip."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from haptic_drivers import fri_packets as fp

# name: (byte offset, struct code, count), little-endian, no padding
MEASUREMENT_TABLE = {
    # header
    "sendSeqCount": (0, "H", 1), "reflSeqCount": (2, "H", 1), "packetSize": (4, "H", 1),
    "datagramId": (6, "H", 1),
    # KRL block (132 bytes from 8)
    "realData": (8, "f", 16), "intData": (72, "i", 16), "boolData": (136, "H", 1),
    "fill": (138, "H", 1),
    # interface state (40 bytes from 140), statistics from 160
    "timestamp": (140, "f", 1), "state": (144, "H", 1), "quality": (146, "H", 1),
    "desiredMsrSampleTime": (148, "f", 1), "desiredCmdSampleTime": (152, "f", 1),
    "safetyLimits": (156, "f", 1), "answerRate": (160, "f", 1), "latency": (164, "f", 1),
    "jitter": (168, "f", 1), "missRate": (172, "f", 1), "missCounter": (176, "I", 1),
    # robot state (36 bytes from 180)
    "power": (180, "H", 1), "control": (182, "H", 1), "error": (184, "H", 1),
    "warning": (186, "H", 1), "temperature": (188, "f", 7),
    # robot data (700 bytes from 216)
    "msrJntPos": (216, "f", 7), "msrCartPos": (244, "f", 12), "cmdJntPos": (292, "f", 7),
    "cmdJntPosFriOffset": (320, "f", 7), "cmdCartPos": (348, "f", 12),
    "cmdCartPosFriOffset": (396, "f", 12), "msrJntTrq": (444, "f", 7),
    "estExtJntTrq": (472, "f", 7), "estExtTcpFT": (500, "f", 6), "jacobian": (524, "f", 42),
    "massMatrix": (692, "f", 49), "gravity": (888, "f", 7),
}
COMMAND_TABLE = {
    "sendSeqCount": (0, "H", 1), "reflSeqCount": (2, "H", 1), "packetSize": (4, "H", 1),
    "datagramId": (6, "H", 1),
    "realData": (8, "f", 16), "intData": (72, "i", 16), "boolData": (136, "H", 1),
    "fill": (138, "H", 1),
    # command (236 bytes from 140)
    "cmdFlags": (140, "I", 1), "jntPos": (144, "f", 7), "cartPos": (172, "f", 12),
    "addJntTrq": (220, "f", 7), "addTcpFT": (248, "f", 6), "jntStiffness": (272, "f", 7),
    "jntDamping": (300, "f", 7), "cartStiffness": (328, "f", 6), "cartDamping": (352, "f", 6),
}
NUMPY_KIND = {"H": np.dtype("<u2"), "i": np.dtype("<i4"), "I": np.dtype("<u4"),
              "f": np.dtype("<f4")}
TABLES = [(fp.MEASUREMENT_DTYPE, MEASUREMENT_TABLE, 916), (fp.COMMAND_DTYPE, COMMAND_TABLE, 376)]


@pytest.mark.parametrize(("dtype", "table", "size"), TABLES, ids=["measurement", "command"])
def test_every_field_sits_at_the_public_headers_offset(dtype, table, size) -> None:
    assert dtype.itemsize == size
    assert list(dtype.names) == list(table)  # same fields, same order, nothing extra
    for name, (offset, code, count) in table.items():
        sub, off = dtype.fields[name][:2]
        assert off == offset, name
        base = sub.base if sub.shape else sub
        assert base == NUMPY_KIND[code], name
        assert (sub.shape or (1,)) == (count,), name
    # the table itself tiles the packet: each field ends where the next begins
    ends = [off + struct.calcsize("<" + code) * n for off, code, n in table.values()]
    starts = [off for off, _, _ in table.values()]
    assert starts[1:] == ends[:-1] and ends[-1] == size
    assert fp.offsets(dtype) == {k: v[0] for k, v in table.items()}


def pack(table: dict, size: int, values: dict) -> bytes:
    """A packet built with struct at the table's offsets only (no fri_packets)."""
    buf = bytearray(size)
    for name, v in values.items():
        off, code, n = table[name]
        struct.pack_into(f"<{n}{code}", buf, off, *(v if n > 1 else [v]))
    return bytes(buf)


def test_a_struct_built_measurement_decodes_field_by_field() -> None:
    rng = np.random.default_rng(3)
    values = {name: ([float(x) for x in rng.normal(size=n).astype(np.float32)] if code == "f"
                     else [int(x) for x in rng.integers(0, 1000, size=n)]) if n > 1
              else (float(np.float32(rng.normal())) if code == "f" else int(rng.integers(1000)))
              for name, (_, code, n) in MEASUREMENT_TABLE.items()}
    values["packetSize"], values["datagramId"] = 916, 0x2006
    rec = fp.decode_measurement(pack(MEASUREMENT_TABLE, 916, values))
    for name, v in values.items():
        np.testing.assert_array_equal(np.atleast_1d(rec[name]), np.atleast_1d(v), err_msg=name)


def test_an_encoded_command_reads_back_with_struct_at_the_table_offsets() -> None:
    q = [0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7]
    data = fp.encode_command(sendSeqCount=7, reflSeqCount=65535, cmdFlags=fp.JNTPOS | 0x30,
                             jntPos=q, jntStiffness=[300.0] * 7, jntDamping=[0.7] * 7,
                             intData=[0] * 14 + [30, 10])
    assert len(data) == 376
    head = struct.unpack_from("<4H", data, 0)
    assert head == (7, 65535, 376, 0x1005)
    assert struct.unpack_from("<I", data, 140)[0] == 0x31
    np.testing.assert_allclose(struct.unpack_from("<7f", data, 144), q, rtol=1e-7)
    np.testing.assert_allclose(struct.unpack_from("<7f", data, 272), [300.0] * 7)
    np.testing.assert_allclose(struct.unpack_from("<7f", data, 300), [0.7] * 7, rtol=1e-7)
    assert struct.unpack_from("<16i", data, 72)[14:] == (30, 10)
    assert fp.decode_command(data)["reflSeqCount"] == 65535  # round trip


def test_round_trip_of_a_measurement() -> None:
    m = np.arange(49, dtype=np.float32) / 10
    data = fp.encode_measurement(sendSeqCount=65535, state=fp.STATE_CMD, quality=fp.PERFECT,
                                 msrJntPos=np.linspace(-1, 1, 7), massMatrix=m)
    rec = fp.decode_measurement(data)
    assert int(rec["sendSeqCount"]) == 65535 and int(rec["state"]) == 2
    np.testing.assert_array_equal(rec["massMatrix"], m)
    np.testing.assert_allclose(rec["msrJntPos"], np.linspace(-1, 1, 7), rtol=1e-7)


@pytest.mark.parametrize("data", [
    b"", bytes(915), bytes(917), bytes(376),  # wrong sizes (a command is not a measurement)
], ids=["empty", "915", "917", "command-size"])
def test_wrong_sizes_are_refused(data) -> None:
    with pytest.raises(fp.FriPacketError, match="bytes"):
        fp.decode_measurement(data)


def test_wrong_id_or_header_size_is_refused() -> None:
    good = bytearray(fp.encode_measurement())
    bad_id = bytearray(good)
    struct.pack_into("<H", bad_id, 6, 0x1005)
    with pytest.raises(fp.FriPacketError, match="datagramId"):
        fp.decode_measurement(bytes(bad_id))
    bad_size = bytearray(good)
    struct.pack_into("<H", bad_size, 4, 900)
    with pytest.raises(fp.FriPacketError, match="packetSize"):
        fp.decode_measurement(bytes(bad_size))
    with pytest.raises(fp.FriPacketError, match="datagramId"):
        fp.decode_command(fp.encode_measurement()[:376])


def test_sequence_counters_wrap() -> None:
    assert fp.seq_after(0, 65535) and fp.seq_after(5, 3) and not fp.seq_after(3, 5)
    assert not fp.seq_after(7, 7)
