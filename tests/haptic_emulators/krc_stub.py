"""A minimal hand-written FRI remote for the KRC emulator's tests (fri_packets only, no driver)."""

from __future__ import annotations

import numpy as np
from haptic_description.robot import default_robot
from haptic_drivers import fri_packets as fp

PERIOD = 0.008
STIFFNESS = np.asarray(default_robot().impedance.stiffness)


def as_record(packet: bytes | np.void) -> np.void:
    return fp.decode_measurement(packet) if isinstance(packet, bytes) else packet


class StubRemote:
    """Answers a measurement packet with the fields a test chooses; by default it mirrors the
    KRC's setpoint and asks, over the KRL block, for joint impedance and a start."""

    def __init__(self, flags: int = fp.JOINT_IMPEDANCE_FLAGS,
                 strategy: int = fp.KRL_STRATEGY_JOINT_IMP,
                 request: int = fp.KRL_REQUEST_START) -> None:
        self.flags, self.strategy, self.request = flags, strategy, request
        self.seq = 0

    def answer(self, packet: bytes | np.void, *, q: np.ndarray | None = None,
               stiffness: np.ndarray | None = None, damping: np.ndarray | float = 0.7,
               torque: np.ndarray | None = None, flags: int | None = None,
               request: int | None = None, refl: int | None = None) -> bytes:
        msr = as_record(packet)
        self.seq = (self.seq + 1) & 0xFFFF
        ints = np.zeros(fp.USER_SIZE, dtype=np.int32)
        ints[fp.KRL_STRATEGY_INDEX] = self.strategy
        ints[fp.KRL_REQUEST_INDEX] = self.request if request is None else request
        mirror = msr["cmdJntPos"].astype(float) + msr["cmdJntPosFriOffset"]
        return fp.encode_command(
            sendSeqCount=self.seq,
            reflSeqCount=int(msr["sendSeqCount"]) if refl is None else refl,
            intData=ints, cmdFlags=self.flags if flags is None else flags,
            jntPos=mirror if q is None else q,
            jntStiffness=STIFFNESS if stiffness is None else stiffness,
            jntDamping=np.broadcast_to(damping, (fp.LBR_MNJ,)),
            addJntTrq=np.zeros(fp.LBR_MNJ) if torque is None else torque)
