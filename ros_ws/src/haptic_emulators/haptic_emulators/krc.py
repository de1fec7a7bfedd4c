"""KrcCore: the FRI side of an emulated KUKA KRC2 (its KRL program included), pure and
clock-free: every call takes ``now`` (s, any monotonic clock), nothing reads a clock or a socket.

The KRC sends one measurement packet per period (``measurement(now)``) and takes the remote's
answer to it (``answer(now, data)``). Between them it runs what a KRC and the lab's KRL program
(Stanford FRIControl.src convention, fri_packets.KRL_*) do:

Modes. ``open`` (friOpen) gives MON: the arm holds the KRC's own setpoint (the measured
position at open), answers are only mirrored (checked, never applied). CMD (friStart) is entered
only when, in MON, the remote asks for it over the KRL block (FRM_INT[15] = 30 joint impedance,
FRM_INT[16] = 10 start), its last cmdFlags suit joint impedance (JNTPOS set, only
JNTPOS/JNTTRQ/JNTSTIFF/JNTDAMP) and the quality has been >= ``start_quality`` (PERFECT, as the
public KRL programs wait for) for ``settle_cycles`` (20) consecutive cycles. CMD returns to MON
on a stop request (FRM_INT[16] = 20), on quality below ``min_quality`` (OK), on
``miss_streak`` (3) misses in a row, on cmdFlags that changed, and on any command a KRC would
refuse (the safety reaction: the arm holds its last accepted target). The KRL program is
level-triggered, as the public ones are: while the start request stands, MON goes back to CMD
after a fresh settle time. A close request (FRM_INT[16] = 30 or 40) drops to MON, sends one last
packet with ack 30, then nothing: OFF (friClose; ``open`` again to restart). The ack,
TO_INT[16], is 10 in MON, 20 in CMD, 30 at close. The control strategy reported is POSITION
until a joint-impedance start request commits JNT_IMP (it then stays, as $stiffness.strategy
does).

Quality, over the last ``window`` (100) completed cycles (a cycle is answered when an answer
with its sendSeqCount as reflSeqCount came before the next packet; latency = answer time -
send time):
- PERFECT: >= 99 % of the cycles answered within 1/4 period;
- OK: >= 95 % answered within 1/2 period;
- BAD: >= 80 % answered;
- UNACCEPTABLE: less, or ``miss_streak`` misses in a row, or fewer than ``min_samples`` (10)
  cycles since open.
Statistics in the packet: answerRate and missRate over the window (fractions), latency (mean)
and jitter (standard deviation) of the window's answered latencies in s, missCounter: misses
since open.

Commands in CMD (joint impedance), refused unless: every used value finite; jntPos inside the
joint range (MJCF, less ``joint_margin``); no joint more than ``max_step`` from the target in
force (at the switch: the KRC's setpoint, so a remote that did not mirror gets the "FRI
interpolation error"); stiffness in [0, max_stiffness]; damping ratio in [0, 1]; feed-forward
torque within the drive limits. Damping: FRI carries a ratio; the arm takes absolute damping
D_i = 2 ratio_i sqrt(K_i M_ii), with M_ii from the mass matrix of the last measurement packet
(the one the remote saw, so a remote converting back with it gets exactly the damping it
meant); a D_i above the simulator's max_damping (its stability limit) is refused too. A field
whose flag is not set keeps the value in force (the damping ratio in force starts at 0.7, the
KRL default). Every refusal and drop is counted by reason.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from haptic_drivers import fri_packets as fp

N_JOINTS = fp.LBR_MNJ
DRIVES_ON = (1 << N_JOINTS) - 1  # robot.power: one bit per joint
JNT_IMP_ALLOWED = fp.JNTPOS | fp.JNTTRQ | fp.JNTSTIFF | fp.JNTDAMP
DEFAULT_DAMPING_RATIO = 0.7  # KRL's $stiffness.axisdamping default
TEMPERATURE = 30.0  # degC reported for every drive
_IDENTITY_FRAME = np.array([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0], dtype=np.float32)

# Datagrams dropped before any mode logic (counted, nothing else changes).
DATAGRAM_REFUSALS = ("wrong_size", "wrong_id", "stale", "duplicate", "after_close")
# Reasons CMD falls back to MON.
DROP_REASONS = ("quality", "miss_streak", "stop_request", "close_request", "flags_changed",
                "not_finite", "joint_limit", "jump", "stiffness", "damping", "damping_limit",
                "torque")
OTHER_COUNTS = ("measurements", "answers", "misses", "mirrored", "mon_not_mirrored", "applied",
                "cmd_entries", "strategy_refused", "start_blocked_flags", "opens", "closes")


class Arm(Protocol):
    """What the KRC needs of the arm (haptic_emulators.arm_physics.MujocoArm)."""

    q_min: np.ndarray
    q_max: np.ndarray
    tau_max: np.ndarray
    max_stiffness: np.ndarray
    max_damping: np.ndarray

    def measured(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
    def mass_matrix(self) -> np.ndarray: ...
    def gravity(self) -> np.ndarray: ...
    def jacobian(self) -> np.ndarray: ...
    def cart_pose(self) -> np.ndarray: ...
    def est_ext_torque(self) -> np.ndarray: ...
    def est_tcp_wrench(self) -> np.ndarray: ...
    def command(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
    def apply(self, q: np.ndarray, stiffness: np.ndarray, damping_abs: np.ndarray,
              add_torque: np.ndarray | None = None) -> None: ...
    def hold(self, at_measured: bool = False) -> np.ndarray: ...


@dataclass(frozen=True)
class KrcConfig:
    """The KRC's timing, quality and command rules (module docstring)."""

    period: float = 0.008  # s, friOpen's period (robot.yaml cycle_time)
    window: int = 100  # cycles of the quality / statistics window
    min_samples: int = 10  # cycles after open before any quality above UNACCEPTABLE
    perfect_latency: float = 0.25  # fraction of the period
    ok_latency: float = 0.5  # fraction of the period
    perfect_fraction: float = 0.99
    ok_fraction: float = 0.95
    bad_fraction: float = 0.80
    miss_streak: int = 3  # misses in a row: UNACCEPTABLE, CMD -> MON
    start_quality: int = fp.PERFECT
    min_quality: int = fp.OK
    settle_cycles: int = 20
    max_step: float = 0.15  # rad per cycle (robot.yaml max_command_step)
    joint_margin: float = 0.0  # rad inside the MJCF range
    mirror_tolerance: float = 1e-4  # rad: a MON answer further from the setpoint is counted

    def __post_init__(self) -> None:
        if not 0.001 <= self.period <= 0.1:
            raise ValueError(f"period must be in [0.001, 0.1] s (friOpen 1-100 ms), got "
                             f"{self.period}")
        if not (isinstance(self.window, int) and 1 <= self.min_samples <= self.window):
            raise ValueError("need 1 <= min_samples <= window (ints)")
        if not 0 < self.perfect_latency <= self.ok_latency <= 1:
            raise ValueError("need 0 < perfect_latency <= ok_latency <= 1 (period fractions)")
        if not 0 < self.bad_fraction <= self.ok_fraction <= self.perfect_fraction <= 1:
            raise ValueError("need 0 < bad_fraction <= ok_fraction <= perfect_fraction <= 1")
        if self.miss_streak < 1 or self.settle_cycles < 1:
            raise ValueError("miss_streak and settle_cycles must be >= 1")
        if not fp.BAD <= self.min_quality <= self.start_quality <= fp.PERFECT:
            raise ValueError("need BAD <= min_quality <= start_quality <= PERFECT")
        if not (self.max_step > 0 and self.joint_margin >= 0 and self.mirror_tolerance > 0):
            raise ValueError("max_step, mirror_tolerance must be > 0, joint_margin >= 0")

    @classmethod
    def from_robot(cls, robot: object | None = None, **overrides: object) -> KrcConfig:
        """Period and step bound from robot.yaml (default_robot()), then ``overrides``."""
        if robot is None:
            from haptic_description.robot import default_robot
            robot = default_robot()
        r = robot.robot  # type: ignore[attr-defined]
        values: dict[str, object] = {"period": float(r["cycle_time"]),
                                     "max_step": float(r["max_command_step"])}
        values.update(overrides)
        return cls(**values)  # type: ignore[arg-type]


class KrcCore:
    """One KRC's FRI interface and KRL handshake over an arm; see the module docstring."""

    def __init__(self, arm: Arm, config: KrcConfig | None = None) -> None:
        self.arm = arm
        self.config = config or KrcConfig()
        self.counts = dict.fromkeys(DATAGRAM_REFUSALS + DROP_REASONS + OTHER_COUNTS, 0)
        self.state = fp.STATE_OFF
        self.quality = fp.UNACCEPTABLE
        self.control = fp.POSITION
        self.ack = 0
        self._t_boot: float | None = None
        self._rec = np.zeros(1, dtype=fp.MEASUREMENT_DTYPE)
        self._lat = np.full(self.config.window, math.inf)  # ring buffer; inf: a miss
        self._n = 0  # cycles in the window
        self._i = 0  # next slot
        self._reset_interface()

    def _reset_interface(self) -> None:
        self._seq = 0
        self._remote_seq = 0
        self._out_seq: int | None = None  # the last measurement sent, awaiting its answer
        self._out_t = 0.0
        self._out_latency: float | None = None
        self._n = self._i = 0
        self._streak = 0
        self.misses_since_open = 0
        self._settle = 0
        self._frm_int = np.zeros(fp.USER_SIZE, dtype=np.int32)
        self._mon_flags: int | None = None
        self._latched: int | None = None
        self._refused_request: tuple[str, int] | None = None
        self._closing = False
        self._setpoint = np.zeros(N_JOINTS)  # cmdJntPos: the KRL program's own position
        self._offset = np.zeros(N_JOINTS)  # cmdJntPosFriOffset: the remote's offset in CMD
        self._ratio = np.full(N_JOINTS, DEFAULT_DAMPING_RATIO)
        self._m_diag: np.ndarray | None = None

    # ------------------------------------------------------------------ friOpen / friClose
    @property
    def is_open(self) -> bool:
        return self.state != fp.STATE_OFF

    def open(self, now: float) -> None:
        """friOpen: MON, holding the measured position; no effect when already open."""
        if self.is_open:
            return
        if self._t_boot is None:
            self._t_boot = float(now)
        self._reset_interface()
        self._setpoint = self.arm.hold(at_measured=True)
        self.state, self.quality, self.control = fp.STATE_MON, fp.UNACCEPTABLE, fp.POSITION
        self.ack = fp.KRL_ACK_OPENED
        self.counts["opens"] += 1

    def close(self, now: float) -> None:
        """friClose (the KRC stopping, or the KRL program closing): OFF, the arm holds."""
        if not self.is_open:
            return
        self.arm.hold()
        self.state, self.quality, self.ack = fp.STATE_OFF, fp.UNACCEPTABLE, fp.KRL_ACK_CLOSED
        self._out_seq = None
        self.counts["closes"] += 1

    # ------------------------------------------------------------------ one cycle
    def measurement(self, now: float) -> bytes:
        """The next measurement packet (916 bytes), sent now. Ends the previous cycle (a miss
        if it was not answered), updates quality and mode, then reads the arm."""
        if not self.is_open:
            raise RuntimeError("the FRI interface is closed (friOpen first)")
        self._end_cycle()
        self.quality = self._quality()
        self._supervise()
        self._seq = (self._seq + 1) & 0xFFFF
        data = self._build(now)
        self._out_seq, self._out_t, self._out_latency = self._seq, float(now), None
        self.counts["measurements"] += 1
        if self._closing:
            self.close(now)
        return data

    def _end_cycle(self) -> None:
        if self._out_seq is None:
            return
        latency = self._out_latency
        if latency is None:
            self.counts["misses"] += 1
            self.misses_since_open += 1
            self._streak += 1
            latency = math.inf
        else:
            self._streak = 0
        self._lat[self._i] = latency
        self._i = (self._i + 1) % len(self._lat)
        self._n = min(self._n + 1, len(self._lat))

    def _window(self) -> np.ndarray:
        return self._lat[: self._n] if self._n < len(self._lat) else self._lat

    def _quality(self) -> int:
        c = self.config
        if self._n < c.min_samples or self._streak >= c.miss_streak:
            return fp.UNACCEPTABLE
        lat = self._window()
        if np.mean(lat <= c.perfect_latency * c.period) >= c.perfect_fraction:
            return fp.PERFECT
        if np.mean(lat <= c.ok_latency * c.period) >= c.ok_fraction:
            return fp.OK
        if np.mean(np.isfinite(lat)) >= c.bad_fraction:
            return fp.BAD
        return fp.UNACCEPTABLE

    def statistics(self) -> dict[str, float | int]:
        """answerRate, latency, jitter, missRate, missCounter as the packet carries them."""
        lat = self._window()
        answered = lat[np.isfinite(lat)]
        rate = float(len(answered) / len(lat)) if len(lat) else 0.0
        return {"answerRate": rate,
                "latency": float(answered.mean()) if len(answered) else 0.0,
                "jitter": float(answered.std()) if len(answered) else 0.0,
                "missRate": 1.0 - rate if len(lat) else 0.0,
                "missCounter": self.misses_since_open}

    def _supervise(self) -> None:
        """The KRC's supervision and the KRL program's loop, once per cycle."""
        c = self.config
        if self.state == fp.STATE_CMD:
            if self._streak >= c.miss_streak:
                self._drop("miss_streak")
            elif self.quality < c.min_quality:
                self._drop("quality")
        request = int(self._frm_int[fp.KRL_REQUEST_INDEX])
        strategy = int(self._frm_int[fp.KRL_STRATEGY_INDEX])
        if request != fp.KRL_REQUEST_START:
            self._refused_request = None
        if request in (fp.KRL_REQUEST_CLOSE, fp.KRL_REQUEST_CLOSE + 10):
            if self.state == fp.STATE_CMD:
                self._drop("close_request")
            self._closing = True
            self.ack = fp.KRL_ACK_CLOSED
            return
        if request == fp.KRL_REQUEST_STOP and self.state == fp.STATE_CMD:
            self._drop("stop_request")
        elif request == fp.KRL_REQUEST_START and self.state == fp.STATE_MON:
            self._try_start(strategy)
        else:
            self._settle = 0
        self.ack = fp.KRL_ACK_STARTED if self.state == fp.STATE_CMD else fp.KRL_ACK_OPENED

    def _try_start(self, strategy: int) -> None:
        if strategy != fp.KRL_STRATEGY_JOINT_IMP:
            self._refuse_start("strategy_refused", strategy)
            return
        self.control = fp.JNT_IMP  # $stiffness.strategy committed before friStart
        flags = self._mon_flags
        if flags is None or not flags & fp.JNTPOS or flags & ~JNT_IMP_ALLOWED:
            self._refuse_start("start_blocked_flags", -1 if flags is None else flags)
            return
        self._refused_request = None
        if self.quality < self.config.start_quality:
            self._settle = 0
            return
        self._settle += 1
        if self._settle >= self.config.settle_cycles:
            self.state, self._latched, self._settle = fp.STATE_CMD, flags, 0
            self.counts["cmd_entries"] += 1

    def _refuse_start(self, reason: str, detail: int) -> None:
        """Count a start request that cannot be honoured once, not once per cycle."""
        self._settle = 0
        key = (reason, detail)
        if self._refused_request != key:
            self._refused_request = key
            self.counts[reason] += 1

    def _drop(self, reason: str) -> None:
        """CMD -> MON: the arm holds the target in force, which becomes the KRC's setpoint."""
        self.counts[reason] += 1
        if self.state != fp.STATE_CMD:
            return
        self._setpoint = self.arm.hold()
        self._offset[:] = 0.0
        self.state, self._latched, self._settle = fp.STATE_MON, None, 0
        self.ack = fp.KRL_ACK_OPENED

    def _build(self, now: float) -> bytes:
        arm, rec, c = self.arm, self._rec[0], self.config
        q, _qd, tau = arm.measured()
        mass = arm.mass_matrix()
        self._m_diag = np.diag(mass).copy()
        pose = arm.cart_pose().reshape(-1)
        stats = self.statistics()
        rec["sendSeqCount"], rec["reflSeqCount"] = self._seq, self._remote_seq
        rec["packetSize"], rec["datagramId"] = fp.MEASUREMENT_SIZE, fp.MEASUREMENT_ID
        rec["intData"][fp.KRL_ACK_INDEX] = self.ack
        rec["timestamp"] = now - (self._t_boot or 0.0)
        rec["state"], rec["quality"] = self.state, self.quality
        rec["desiredMsrSampleTime"] = rec["desiredCmdSampleTime"] = c.period
        for name, value in stats.items():
            rec[name] = value
        rec["power"] = DRIVES_ON if self.is_open else 0
        rec["control"] = self.control
        rec["temperature"] = TEMPERATURE
        rec["msrJntPos"] = q
        rec["msrCartPos"] = pose
        rec["cmdJntPos"] = self._setpoint
        rec["cmdJntPosFriOffset"] = self._offset
        rec["cmdCartPos"] = pose  # the emulator computes no FK at the setpoint
        rec["cmdCartPosFriOffset"] = _IDENTITY_FRAME
        rec["msrJntTrq"] = tau
        rec["estExtJntTrq"] = arm.est_ext_torque()
        rec["estExtTcpFT"] = arm.est_tcp_wrench()
        rec["jacobian"] = arm.jacobian().reshape(-1)
        rec["massMatrix"] = mass.reshape(-1)
        rec["gravity"] = arm.gravity()
        return self._rec.tobytes()

    # ------------------------------------------------------------------ the remote's answer
    def answer(self, now: float, data: bytes) -> str:
        """Take one command datagram received at ``now``. Returns what happened: "applied",
        "mirrored" (MON), or the reason it was refused (a DATAGRAM_REFUSALS or DROP_REASONS
        name); every outcome is counted."""
        if not self.is_open:
            return self._count("after_close")
        if len(data) != fp.COMMAND_SIZE:
            return self._count("wrong_size")
        try:
            rec = fp.decode_command(data)
        except fp.FriPacketError:
            return self._count("wrong_id")
        if self._out_seq is None or int(rec["reflSeqCount"]) != self._out_seq:
            return self._count("stale")
        if self._out_latency is not None:
            return self._count("duplicate")
        self._out_latency = max(0.0, float(now) - self._out_t)
        self.counts["answers"] += 1
        self._remote_seq = int(rec["sendSeqCount"])
        self._frm_int = rec["intData"].copy()
        flags = int(rec["cmdFlags"])
        if self.state != fp.STATE_CMD:
            self._mon_flags = flags
            target = self._setpoint + self._offset
            if flags & fp.JNTPOS and not np.all(
                    np.abs(rec["jntPos"] - target) <= self.config.mirror_tolerance):
                self.counts["mon_not_mirrored"] += 1
            return self._count("mirrored")
        if flags != self._latched:
            self._drop("flags_changed")
            return "flags_changed"
        checked = self._check(rec, flags)
        if isinstance(checked, str):
            self._drop(checked)
            return checked
        q, k, d, tau = checked
        self.arm.apply(q, k, d, tau)
        self._offset = q - self._setpoint
        if flags & fp.JNTDAMP:
            self._ratio = rec["jntDamping"].astype(float)
        return self._count("applied")

    def _count(self, what: str) -> str:
        self.counts[what] += 1
        return what

    def _check(self, rec: np.void, flags: int
               ) -> str | tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The command the arm gets, or the reason a KRC would refuse it."""
        arm, c = self.arm, self.config
        used = ["jntPos"] + [name for flag, name in ((fp.JNTSTIFF, "jntStiffness"),
                                                     (fp.JNTDAMP, "jntDamping"),
                                                     (fp.JNTTRQ, "addJntTrq")) if flags & flag]
        if not all(np.all(np.isfinite(rec[name])) for name in used):
            return "not_finite"
        q = rec["jntPos"].astype(float)
        if np.any(q < arm.q_min + c.joint_margin) or np.any(q > arm.q_max - c.joint_margin):
            return "joint_limit"
        if np.any(np.abs(q - (self._setpoint + self._offset)) > c.max_step):
            return "jump"
        k_now = arm.command()[1]
        k = rec["jntStiffness"].astype(float) if flags & fp.JNTSTIFF else k_now
        if np.any(k < 0) or np.any(k > arm.max_stiffness):
            return "stiffness"
        if flags & fp.JNTDAMP:
            ratio = rec["jntDamping"].astype(float)
            if np.any(ratio < 0) or np.any(ratio > 1):
                return "damping"
        else:
            ratio = self._ratio
        m_diag = self._m_diag if self._m_diag is not None else np.diag(arm.mass_matrix())
        d = absolute_damping(ratio, k, m_diag)
        if np.any(d > arm.max_damping):
            return "damping_limit"
        tau = rec["addJntTrq"].astype(float) if flags & fp.JNTTRQ else np.zeros(N_JOINTS)
        if np.any(np.abs(tau) > arm.tau_max):
            return "torque"
        return q, k, d, tau

    # ------------------------------------------------------------------ reporting
    def status(self) -> dict[str, object]:
        """Mode, quality, handshake, statistics and every counter, flat (one diagnostics
        key-value each); ``drops``: CMD -> MON falls the remote did not ask for."""
        return {"state": fp.STATE_NAMES[self.state],
                "quality": fp.QUALITY_NAMES[self.quality],
                "control": fp.STRATEGY_NAMES.get(self.control, str(self.control)),
                "ack": int(self.ack), "request": int(self._frm_int[fp.KRL_REQUEST_INDEX]),
                "strategy": int(self._frm_int[fp.KRL_STRATEGY_INDEX]),
                "send_seq": int(self._seq), "settle": int(self._settle),
                "period": self.config.period, **self.statistics(),
                "drops": sum(self.counts[r] for r in DROP_REASONS
                             if r not in ("stop_request", "close_request")),
                **self.counts}


def absolute_damping(ratio: Sequence[float] | np.ndarray, stiffness: Sequence[float] | np.ndarray,
                     inertia: Sequence[float] | np.ndarray) -> np.ndarray:
    """FRI's normalised joint damping to N m s/rad: D = 2 ratio sqrt(K M_ii)."""
    k = np.asarray(stiffness, float)
    return 2.0 * np.asarray(ratio, float) * np.sqrt(np.maximum(k, 0.0) * np.asarray(inertia, float))


def damping_ratio(damping: Sequence[float] | np.ndarray, stiffness: Sequence[float] | np.ndarray,
                  inertia: Sequence[float] | np.ndarray) -> np.ndarray:
    """The inverse (for a remote): ratio = D / (2 sqrt(K M_ii)); 0 where K M_ii is 0."""
    denom = 2.0 * np.sqrt(np.maximum(np.asarray(stiffness, float), 0.0)
                          * np.asarray(inertia, float))
    d = np.asarray(damping, float)
    return np.divide(d, denom, out=np.zeros_like(d), where=denom > 0)
