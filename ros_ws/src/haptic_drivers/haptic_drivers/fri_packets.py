"""FRI 1.x datagrams (KUKA LWR4 on a KRC2) as numpy structured types: one layout for the driver
and for the emulated KRC.

Re-implemented from the public layout (Stanford FRI library `FRICommunication.h`, v1.2; the
same sizes, ids and masks as KUKA's `friComm.h`): little-endian, no padding, every float IEEE
single precision, uint16 sequence counters that wrap. The KRC sends one 916-byte measurement
packet (datagramId 0x2006) per period; the remote answers each with one 376-byte command packet
(0x1005) whose reflSeqCount is the measurement's sendSeqCount.
`tests/haptic_drivers/test_fri_packets.py` checks every field's offset against a table
written from the header, not from this module.

A datagram of the wrong size or id raises FriPacketError (a ValueError): never half-read.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

LBR_MNJ = 7  # joints
USER_SIZE = 16  # KRL block: 16 reals, 16 ints
FRAME_SIZE = 12  # Cartesian frame: 3 x 4 row-major
CART_VEC = 6

MEASUREMENT_ID = 0x2006
COMMAND_ID = 0x1005
MEASUREMENT_SIZE = 916
COMMAND_SIZE = 376

# cmdFlags
JNTPOS, JNTTRQ, JNTSTIFF, JNTDAMP = 0x0001, 0x0004, 0x0010, 0x0020
CARTPOS, TCPFT, CARTSTIFF, CARTDAMP = 0x0100, 0x0400, 0x1000, 0x2000
JOINT_IMPEDANCE_FLAGS = JNTPOS | JNTSTIFF | JNTDAMP  # what this stack commands
# interface state
STATE_OFF, STATE_MON, STATE_CMD = 0, 1, 2
STATE_NAMES = {STATE_OFF: "off", STATE_MON: "monitor", STATE_CMD: "command"}
# quality
UNACCEPTABLE, BAD, OK, PERFECT = 0, 1, 2, 3
QUALITY_NAMES = {UNACCEPTABLE: "unacceptable", BAD: "bad", OK: "ok", PERFECT: "perfect"}
# robot control strategy ($FRI_STATE / robot.control)
POSITION, CART_IMP, JNT_IMP = 1, 2, 3
STRATEGY_NAMES = {0: "none", POSITION: "position", CART_IMP: "cartesian impedance",
                  JNT_IMP: "joint impedance"}

_F, _U16, _I32, _U32 = "<f4", "<u2", "<i4", "<u4"


def _field(name: str, kind: str, count: int = 1) -> tuple:
    return (name, kind) if count == 1 else (name, kind, (count,))


HEADER = [_field("sendSeqCount", _U16), _field("reflSeqCount", _U16),
          _field("packetSize", _U16), _field("datagramId", _U16)]
KRL = [_field("realData", _F, USER_SIZE), _field("intData", _I32, USER_SIZE),
       _field("boolData", _U16), _field("fill", _U16)]
STATISTICS = [_field("answerRate", _F), _field("latency", _F), _field("jitter", _F),
              _field("missRate", _F), _field("missCounter", _U32)]
INTERFACE_STATE = [_field("timestamp", _F), _field("state", _U16), _field("quality", _U16),
                   _field("desiredMsrSampleTime", _F), _field("desiredCmdSampleTime", _F),
                   _field("safetyLimits", _F), *STATISTICS]
ROBOT_STATE = [_field("power", _U16), _field("control", _U16), _field("error", _U16),
               _field("warning", _U16), _field("temperature", _F, LBR_MNJ)]
ROBOT_DATA = [_field("msrJntPos", _F, LBR_MNJ), _field("msrCartPos", _F, FRAME_SIZE),
              _field("cmdJntPos", _F, LBR_MNJ), _field("cmdJntPosFriOffset", _F, LBR_MNJ),
              _field("cmdCartPos", _F, FRAME_SIZE),
              _field("cmdCartPosFriOffset", _F, FRAME_SIZE),
              _field("msrJntTrq", _F, LBR_MNJ), _field("estExtJntTrq", _F, LBR_MNJ),
              _field("estExtTcpFT", _F, CART_VEC),  # Fx, Fy, Fz, Tz, Ty, Tx
              _field("jacobian", _F, CART_VEC * LBR_MNJ),
              _field("massMatrix", _F, LBR_MNJ * LBR_MNJ), _field("gravity", _F, LBR_MNJ)]
COMMAND = [_field("cmdFlags", _U32), _field("jntPos", _F, LBR_MNJ),
           _field("cartPos", _F, FRAME_SIZE), _field("addJntTrq", _F, LBR_MNJ),
           _field("addTcpFT", _F, CART_VEC), _field("jntStiffness", _F, LBR_MNJ),
           _field("jntDamping", _F, LBR_MNJ), _field("cartStiffness", _F, CART_VEC),
           _field("cartDamping", _F, CART_VEC)]

MEASUREMENT_DTYPE = np.dtype(HEADER + KRL + INTERFACE_STATE + ROBOT_STATE + ROBOT_DATA)
COMMAND_DTYPE = np.dtype(HEADER + KRL + COMMAND)
assert MEASUREMENT_DTYPE.itemsize == MEASUREMENT_SIZE
assert COMMAND_DTYPE.itemsize == COMMAND_SIZE


class FriPacketError(ValueError):
    """A datagram that is not the expected FRI packet (size or id)."""


def offsets(dtype: np.dtype) -> dict[str, int]:
    """Byte offset of every field (for the layout test and for readers of a capture)."""
    return {name: int(dtype.fields[name][1]) for name in dtype.names}


def _decode(data: bytes, dtype: np.dtype, datagram_id: int, what: str) -> np.void:
    if len(data) != dtype.itemsize:
        raise FriPacketError(f"{what}: {len(data)} bytes, expected {dtype.itemsize}")
    rec = np.frombuffer(data, dtype=dtype, count=1)[0]
    if int(rec["datagramId"]) != datagram_id:
        raise FriPacketError(f"{what}: datagramId 0x{int(rec['datagramId']):04x}, expected "
                             f"0x{datagram_id:04x}")
    if int(rec["packetSize"]) != dtype.itemsize:
        raise FriPacketError(f"{what}: packetSize field {int(rec['packetSize'])}, expected "
                             f"{dtype.itemsize}")
    return rec


def decode_measurement(data: bytes) -> np.void:
    """A measurement packet (read-only record: rec['msrJntPos'] is a float32 array)."""
    return _decode(data, MEASUREMENT_DTYPE, MEASUREMENT_ID, "measurement packet")


def decode_command(data: bytes) -> np.void:
    return _decode(data, COMMAND_DTYPE, COMMAND_ID, "command packet")


def _encode(dtype: np.dtype, datagram_id: int, values: Mapping[str, object]) -> bytes:
    rec = np.zeros(1, dtype=dtype)
    for name, value in values.items():
        if name not in dtype.names:
            raise KeyError(f"no field {name!r} in this packet")
        rec[name] = value
    rec["packetSize"], rec["datagramId"] = dtype.itemsize, datagram_id
    return rec.tobytes()


def encode_measurement(**values: object) -> bytes:
    """A measurement packet; fields not given are zero, packetSize and datagramId are set."""
    return _encode(MEASUREMENT_DTYPE, MEASUREMENT_ID, values)


def encode_command(**values: object) -> bytes:
    """A command packet; fields not given are zero, packetSize and datagramId are set."""
    return _encode(COMMAND_DTYPE, COMMAND_ID, values)


def seq_after(a: int, b: int) -> bool:
    """uint16 sequence a comes after b (wrapping)."""
    return 0 < ((a - b) & 0xFFFF) < 0x8000


# KRL handshake over the KRL block (Stanford FRIControl.src convention; KRL indices are 1-based,
# these 0-based): the remote writes $FRI_FRM_INT[15] (strategy) and [16] (start/stop request);
# the KRL program acknowledges in $FRI_TO_INT[16].
KRL_STRATEGY_INDEX = 14  # $FRI_FRM_INT[15]
KRL_REQUEST_INDEX = 15  # $FRI_FRM_INT[16]
KRL_ACK_INDEX = 15  # $FRI_TO_INT[16]
KRL_STRATEGY_JOINT_POSITION, KRL_STRATEGY_CART_IMP, KRL_STRATEGY_JOINT_IMP = 10, 20, 30
KRL_REQUEST_START, KRL_REQUEST_STOP, KRL_REQUEST_CLOSE = 10, 20, 30
KRL_ACK_OPENED, KRL_ACK_STARTED, KRL_ACK_CLOSED = 10, 20, 30
