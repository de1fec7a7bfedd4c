"""FriRemote: the remote side of FRI 1.x (KUKA LWR4 on a KRC2), pure and clock-free.

Given one decoded measurement packet and the time it arrived (``now``: any monotonic clock, in
s, passed in), ``answer`` returns the field values of the one command packet that answers it
(``fri_packets.encode_command(**values)``). No sockets, no ROS: ``fri_backend.FriBackend`` does
the UDP and the arm-driver shell the ROS face.

What reaches the wire (jntPos):
- monitor mode, drives off or interface off: the KRC's own setpoint, mirrored
  (cmdJntPos + cmdJntPosFriOffset), as FRI requires to stay in sync;
- command mode with the joint impedance strategy and quality >= ``min_quality``: the last
  accepted command, once one has arrived *after* the switch to command mode (before it the
  KRC's setpoint at the switch: no jump, no "FRI interpolation error");
- otherwise (quality below the minimum, another strategy, ``hold()``): the measured position,
  latched when the hold began. Each such cycle forgets the accepted command, so only a command
  that arrives after the condition ended moves the arm again.
A lost link (no measurement for ``link_timeout``) forgets the command too, and commands are
refused until the link is back: nothing commanded before the loss is sent after it.

The minimum quality is OK, not PERFECT: a KRC's quality flaps between OK and PERFECT on a
non-real-time remote, and a remote that commands only at PERFECT stalls or jerks between hold
and command (the public KRL programs wait for PERFECT only to *enter* command mode). BAD is
below it: the KRC is about to drop to monitor mode, and answers are late.

cmdFlags (``flags``: joint position, stiffness, damping) are set only while in monitor mode
and kept through command mode, where FRI forbids changing them. A remote that meets the KRC
already in command mode (it restarted) has never set them: it mirrors and asks the KRL program
to stop (monitor), then to start again.

Damping: the contract's damping is absolute (N m s/rad), FRI's a normalised ratio per joint.
ratio_i = D_i / (2 sqrt(K_i M_ii)) with M_ii the diagonal of the mass matrix of the latest
measurement packet (the joint's effective inertia at the present pose). A command whose ratio
would leave [0, ``max_damping_ratio``] (FRI accepts 0..1), or that asks for D > 0 at K = 0, is
refused (ValueError), never clamped. Until a command names gains, the robot.yaml stiffness and
the KRL default ratio 0.7 are sent.

KRL handshake (Stanford FRIControl.src convention, fri_packets.KRL_*): ``request_start()``
writes intData[14] = 30 (joint impedance) and intData[15] = 10 (start); ``request_stop()``
intData[15] = 20. The KRL program acknowledges in the measurement's intData[15]: 10 opened
(monitor), 20 started, 30 closed.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import fri_packets as fp

N = fp.LBR_MNJ
DEFAULT_DAMPING_RATIO = 0.7  # KRL's $stiffness.axisdamping default
QUALITY_BY_NAME = {name: value for value, name in fp.QUALITY_NAMES.items()}
ACK_NAMES = {0: "none", fp.KRL_ACK_OPENED: "opened", fp.KRL_ACK_STARTED: "started",
             fp.KRL_ACK_CLOSED: "closed"}
REQUEST_NAMES = {0: "none", fp.KRL_REQUEST_START: "start", fp.KRL_REQUEST_STOP: "stop"}
REFUSALS = ("size", "id", "packet_size", "source")
WINDOW = 1000  # answers in the turnaround / arrival statistics


def parse_quality(name: str) -> int:
    """``min_quality`` by name: bad, ok or perfect (unacceptable would command at any quality)."""
    q = QUALITY_BY_NAME.get(str(name).strip().lower())
    if q is None or q == fp.UNACCEPTABLE:
        raise ValueError(f"min_quality must be one of bad, ok, perfect, got {name!r}")
    return q


def refusal_reason(data: bytes) -> str:
    """Why a datagram is not a measurement packet: size, id or packet_size (its header field)."""
    if len(data) != fp.MEASUREMENT_SIZE:
        return "size"
    if int.from_bytes(data[6:8], "little") != fp.MEASUREMENT_ID:
        return "id"
    return "packet_size"


def damping_ratio(damping: np.ndarray, stiffness: np.ndarray, inertia: np.ndarray,
                  max_ratio: float = 1.0) -> np.ndarray:
    """FRI's normalised damping for absolute damping (N m s/rad): D / (2 sqrt(K M_ii)).
    ValueError when a joint's ratio is not expressible (outside [0, max_ratio], D > 0 at K = 0,
    no usable inertia)."""
    d, k, m = (np.asarray(v, dtype=float) for v in (damping, stiffness, inertia))
    if not (np.all(np.isfinite(m)) and np.all(m > 0)):
        raise ValueError(f"the mass matrix diagonal {m.tolist()} gives no joint inertia")
    denom = 2.0 * np.sqrt(np.maximum(k, 0.0) * m)
    if np.any((denom == 0) & (d > 0)):
        j = int(np.argmax((denom == 0) & (d > 0)))
        raise ValueError(f"joint {j + 1}: damping {d[j]:g} N m s/rad at stiffness 0 has no "
                         "FRI damping ratio")
    ratio = np.divide(d, denom, out=np.zeros_like(d), where=denom > 0)
    bad = (ratio < 0) | (ratio > max_ratio)
    if bad.any():
        j = int(np.argmax(bad))
        raise ValueError(f"joint {j + 1}: damping {d[j]:g} N m s/rad at stiffness {k[j]:g} "
                         f"N m/rad and inertia {m[j]:.4g} kg m^2 is a damping ratio of "
                         f"{ratio[j]:.3f}, outside FRI's [0, {max_ratio:g}]")
    return ratio


@dataclass
class Command:
    q: np.ndarray  # rad
    stiffness: np.ndarray  # N m/rad
    ratio: np.ndarray  # FRI's normalised damping
    add_torque: np.ndarray  # N m


class FriRemote:
    """One FRI remote's state (see the module docstring). Call ``answer`` for every accepted
    measurement packet, ``refuse`` for every datagram that is not one, ``sent`` with the
    measured turnaround of every answer, ``command``/``hold`` from the driver."""

    def __init__(self, stiffness: Sequence[float], min_quality: str = "ok",
                 link_timeout: float = 0.1, max_damping_ratio: float = 1.0,
                 flags: int = fp.JOINT_IMPEDANCE_FLAGS) -> None:
        self.min_quality = parse_quality(min_quality)
        self.link_timeout = float(link_timeout)
        if not (math.isfinite(self.link_timeout) and self.link_timeout > 0):
            raise ValueError(f"link_timeout must be > 0 s, got {link_timeout}")
        self.max_damping_ratio = float(max_damping_ratio)
        if not 0 < self.max_damping_ratio <= 1:
            raise ValueError(f"max_damping_ratio must be in (0, 1] (FRI's range), got "
                             f"{max_damping_ratio}")
        if not flags & fp.JNTPOS:
            raise ValueError("cmdFlags must include JNTPOS (joint impedance commands a position)")
        self.config_flags = int(flags)
        k = np.asarray(stiffness, dtype=float)
        if k.shape != (N,) or not np.all(np.isfinite(k)) or np.any(k < 0):
            raise ValueError(f"stiffness must be {N} finite values >= 0, got {k.tolist()}")
        self.stiffness = k  # gains in force (sent with every answer)
        self.ratio = np.full(N, DEFAULT_DAMPING_RATIO)
        self.add_torque = np.zeros(N)
        self.flags = 0  # 0: never set (no monitor-mode packet seen yet)
        self.request = 0  # KRL request in force (0 none, 10 start, 20 stop)
        self._command: Command | None = None
        self._hold: np.ndarray | None = None  # latched hold position in command mode
        self._hold_pending = False  # hold() asked: latch the measured position
        self.last: np.void | None = None  # the latest accepted measurement
        self._last_at: float | None = None  # its arrival (now)
        self._link_up = False
        self._seq = 0  # our sendSeqCount
        self._prev_state = fp.STATE_OFF
        self._prev_cmd_ok = False
        self.counts = dict.fromkeys(
            ("received", "answered", "missed", "reordered", "late", "link_losses", "holds",
             "quality_holds", "strategy_holds", "mode_drops", "cmd_entries", "commands",
             "mirrored", "commanded", "held"), 0)
        self.refused = dict.fromkeys(REFUSALS, 0)
        self._turnaround: deque[float] = deque(maxlen=WINDOW)
        self._intervals: deque[float] = deque(maxlen=WINDOW)

    # ------------------------------------------------------------------ driver side
    @property
    def link_up(self) -> bool:
        return self._link_up

    def measured(self) -> np.ndarray | None:
        """msrJntPos of the latest measurement (None before the first)."""
        return None if self.last is None else self.last["msrJntPos"].astype(float)

    def command(self, q: Sequence[float], stiffness: Sequence[float] | None,
                damping: Sequence[float] | None, now: float,
                add_torque: Sequence[float] | None = None) -> None:
        """An accepted ROS command (absolute damping), sent from the next command-mode answer
        on. ValueError (nothing changed) when there is no live link, or for values FRI cannot
        express (damping ratio, torque without the JNTTRQ flag)."""
        if not self.check_link(now):
            raise ValueError("no live link to the KRC (no measurement packet within "
                             f"{self.link_timeout:g} s): nothing is commanded without one")
        q_arr = _vector(q, "position")
        k = self.stiffness if stiffness is None else _vector(stiffness, "stiffness")
        if np.any(k < 0):
            raise ValueError(f"stiffness must be >= 0, got {k.tolist()}")
        if damping is None:
            ratio = self.ratio  # empty damping keeps the damping ratio in force
        else:
            m_diag = np.diag(np.asarray(self.last["massMatrix"], float).reshape(N, N))
            ratio = damping_ratio(_vector(damping, "damping"), k, m_diag, self.max_damping_ratio)
        tau = np.zeros(N) if add_torque is None else _vector(add_torque, "torque")
        if np.any(tau != 0) and not self.config_flags & fp.JNTTRQ:
            raise ValueError("feed-forward torque needs the JNTTRQ cmdFlag (it would be "
                             "silently unused)")
        self._command = Command(q_arr, k, ratio, tau)
        self.stiffness, self.ratio, self.add_torque = k, ratio, tau
        self._hold_pending = False
        self.counts["commands"] += 1

    def hold(self) -> None:
        """No command for the contract's command_timeout: hold the measured position (latched
        at the next answer) and forget the command."""
        self._command = None
        self._hold_pending = True
        self.add_torque = np.zeros(N)
        self.counts["holds"] += 1

    def request_start(self) -> None:
        """Ask the KRL program for command mode in joint impedance (friStart)."""
        self.request = fp.KRL_REQUEST_START

    def request_stop(self) -> None:
        """Ask the KRL program for monitor mode (friStop)."""
        self.request = fp.KRL_REQUEST_STOP

    def check_link(self, now: float) -> bool:
        """True while a measurement came within link_timeout before ``now``; the first call
        that finds it lost forgets the command (counted once per loss)."""
        if self._link_up and (self._last_at is None or now - self._last_at > self.link_timeout):
            self._link_up = False
            self._command, self._hold = None, None
            self.counts["link_losses"] += 1
        return self._link_up

    # ------------------------------------------------------------------ wire side
    def refuse(self, reason: str) -> None:
        """Count a datagram refused before decoding (REFUSALS); nothing else changes."""
        self.refused[reason] += 1

    def skip(self, msr: np.void, now: float) -> None:
        """A measurement received but left unanswered because a newer one was already waiting:
        its sequence and arrival count (the link was alive), it gets no answer."""
        self.check_link(now)
        self._track_sequence(msr, now)
        self.last, self._last_at, self._link_up = msr, float(now), True
        self.counts["late"] += 1

    def sent(self, turnaround: float) -> None:
        """The measured time from a measurement's arrival to its answer leaving (s)."""
        self.counts["answered"] += 1
        self._turnaround.append(float(turnaround))

    def answer(self, msr: np.void, now: float) -> dict[str, object]:
        """The command packet's fields (encode_command(**values)) answering ``msr``."""
        self.check_link(now)  # a gap longer than link_timeout: forget before anything else
        self._track_sequence(msr, now)
        self.last, self._last_at, self._link_up = msr, float(now), True
        state, quality = int(msr["state"]), int(msr["quality"])
        setpoint = (msr["cmdJntPos"].astype(float) + msr["cmdJntPosFriOffset"].astype(float))
        drives_on = int(msr["power"]) != 0
        in_cmd = state == fp.STATE_CMD and drives_on
        if state == fp.STATE_MON:
            self.flags = self.config_flags  # the only mode where cmdFlags may change
        request = self.request
        if in_cmd and self.flags == 0:
            request = fp.KRL_REQUEST_STOP  # met in command mode: back to monitor, set flags
        jnt_pos = setpoint
        cmd_ok = False
        if not in_cmd:
            if self._prev_state == fp.STATE_CMD and state != fp.STATE_CMD:
                self.counts["mode_drops"] += 1
            self._command, self._hold, self._hold_pending = None, None, False
            self.counts["mirrored"] += 1
        elif self.flags == 0:
            self._command, self._hold = None, None
            self.counts["mirrored"] += 1
        else:
            entry = self._prev_state != fp.STATE_CMD
            if entry or (self._hold is None and self._command is None):
                self.counts["cmd_entries"] += entry
                self._command, self._hold = None, setpoint  # no jump at the switch
            cmd_ok = quality >= self.min_quality and int(msr["control"]) == fp.JNT_IMP
            if not cmd_ok and self._prev_cmd_ok:
                key = "quality_holds" if quality < self.min_quality else "strategy_holds"
                self.counts[key] += 1
            if self._hold_pending or (not cmd_ok and self._prev_cmd_ok):
                self._hold = msr["msrJntPos"].astype(float)  # hold the measured position
                self._hold_pending = False
            if not cmd_ok:
                self._command = None  # only a command after the condition ends moves again
            if cmd_ok and self._command is not None:
                jnt_pos = self._command.q
                self._hold = None
                self.counts["commanded"] += 1
            else:
                jnt_pos = self._hold if self._hold is not None else setpoint
                self.counts["held"] += 1
        self._prev_state = state if drives_on else fp.STATE_OFF
        self._prev_cmd_ok = cmd_ok
        self._seq = (self._seq + 1) & 0xFFFF
        int_data = np.zeros(fp.USER_SIZE, dtype=np.int32)
        if request:
            int_data[fp.KRL_STRATEGY_INDEX] = fp.KRL_STRATEGY_JOINT_IMP
            int_data[fp.KRL_REQUEST_INDEX] = request
        torque = self.add_torque if (cmd_ok and self._command is not None) else np.zeros(N)
        return {"sendSeqCount": self._seq, "reflSeqCount": int(msr["sendSeqCount"]),
                "intData": int_data, "cmdFlags": self.flags, "jntPos": jnt_pos,
                "jntStiffness": self.stiffness, "jntDamping": self.ratio, "addJntTrq": torque}

    def _track_sequence(self, msr: np.void, now: float) -> None:
        self.counts["received"] += 1
        seq = int(msr["sendSeqCount"])
        if self.last is not None and self._link_up:
            prev = int(self.last["sendSeqCount"])
            if fp.seq_after(seq, prev):
                self.counts["missed"] += ((seq - prev) & 0xFFFF) - 1
            else:
                self.counts["reordered"] += 1
            if self._last_at is not None:
                self._intervals.append(float(now) - self._last_at)

    # ------------------------------------------------------------------ reporting
    def status(self) -> dict[str, str]:
        """driver/info status: FRI state, quality, strategy, handshake, the KRC's statistics
        and the driver's own (every value a string)."""
        out: dict[str, str] = {"link": "up" if self._link_up else "down"}
        m = self.last
        if m is None:
            out.update(fri_state="no measurement yet", quality="none", strategy="none")
        else:
            out.update(
                fri_state=fp.STATE_NAMES.get(int(m["state"]), str(int(m["state"]))),
                quality=fp.QUALITY_NAMES.get(int(m["quality"]), str(int(m["quality"]))),
                strategy=fp.STRATEGY_NAMES.get(int(m["control"]), str(int(m["control"]))),
                drives="on" if int(m["power"]) else "off",
                krl_ack=ACK_NAMES.get(int(m["intData"][fp.KRL_ACK_INDEX]),
                                      str(int(m["intData"][fp.KRL_ACK_INDEX]))),
                krc_sample_time_ms=f"{float(m['desiredMsrSampleTime']) * 1e3:.3g}",
                krc_answer_rate=f"{float(m['answerRate']):.4g}",
                krc_latency=f"{float(m['latency']):.4g}",
                krc_jitter=f"{float(m['jitter']):.4g}",
                krc_miss_rate=f"{float(m['missRate']):.4g}",
                krc_miss_counter=str(int(m["missCounter"])))
        out["krl_request"] = REQUEST_NAMES.get(self.request, str(self.request))
        out["cmd_flags"] = f"0x{self.flags:04x}"
        out["min_quality"] = fp.QUALITY_NAMES[self.min_quality]
        out["commanding"] = "yes" if self._prev_cmd_ok and self._command is not None else "no"
        out.update({k: str(v) for k, v in self.counts.items()})
        out.update({f"refused_{k}": str(v) for k, v in self.refused.items()})
        c = self.counts
        expected = c["received"] + c["missed"]
        out["answer_rate"] = f"{c['answered'] / expected:.4g}" if expected else "0"
        out["miss_rate"] = f"{c['missed'] / expected:.4g}" if expected else "0"
        if self._turnaround:
            t = np.asarray(self._turnaround) * 1e3
            out["turnaround_p50_ms"] = f"{np.percentile(t, 50):.4g}"
            out["turnaround_p99_ms"] = f"{np.percentile(t, 99):.4g}"
            out["turnaround_max_ms"] = f"{t.max():.4g}"
        if self._intervals:
            iv = np.asarray(self._intervals) * 1e3
            out["period_ms"] = f"{iv.mean():.4g}"
            out["jitter_ms"] = f"{iv.std():.4g}"
        return out


def _vector(values: Sequence[float], what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (N,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be {N} finite values, got {np.asarray(values).tolist()}")
    return arr
