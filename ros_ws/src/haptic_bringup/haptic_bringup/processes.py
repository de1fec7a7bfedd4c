"""Start and stop ROS node processes: shared by the launcher and the test harness.

There is no `ros2 run` with PyPI wheels, so executables are resolved the way it does it:
`<prefix>/lib/<package>/<executable>` for each prefix on AMENT_PREFIX_PATH.
"""

from __future__ import annotations

import ctypes
import fcntl
import os
import random
import signal
import subprocess
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

MAX_DOMAIN_ID = 232  # 233+ fails in Fast DDS ("port number too high")
_PR_SET_PDEATHSIG = 1


class ExecutableNotFound(LookupError):
    """A node's package/executable is not installed in any sourced prefix."""


def resolve_executable(package: str, executable: str) -> Path:
    """Return the installed path of `executable` from `package`, or raise ExecutableNotFound."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes:
        candidate = Path(prefix) / "lib" / package / executable
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    raise ExecutableNotFound(
        f"no executable '{executable}' in package '{package}' on AMENT_PREFIX_PATH "
        f"({len(prefixes)} prefixes): is ros_ws built and sourced (tools/ros_env.sh)?"
    )


def check_domain_id(domain_id: int) -> int:
    """Validate a ROS_DOMAIN_ID; 0..232 work with Fast DDS on one host."""
    if not 0 <= int(domain_id) <= MAX_DOMAIN_ID:
        raise ValueError(f"ROS domain id must be in 0..{MAX_DOMAIN_ID}, got {domain_id}")
    return int(domain_id)


def ros_args(
    node_name: str | None = None,
    params_files: Sequence[str | os.PathLike] = (),
    remappings: Mapping[str, str] | None = None,
) -> list[str]:
    """Build the `--ros-args ...` tail of a node's command line (later params files win)."""
    args = ["--ros-args"]
    if node_name:
        args += ["-r", f"__node:={node_name}"]
    for src, dst in (remappings or {}).items():
        args += ["-r", f"{src}:={dst}"]
    for path in params_files:
        args += ["--params-file", str(path)]
    return args if len(args) > 1 else []


def write_overrides(parameters: Mapping[str, object], directory: Path, node_name: str) -> Path:
    """Write single parameter overrides as a params file, to pass after all the others.

    Why a file, keyed by the node's name: rcl gives `--params-file` values precedence over `-p`
    ones, and a node-name key precedence over a `/**` one, so an override given with `-p` or
    under `/**` would silently lose against the node's own params file.
    """
    import yaml

    path = Path(directory) / f"{node_name}.overrides.yaml"
    path.write_text(yaml.safe_dump({node_name: {"ros__parameters": dict(parameters)}}))
    return path


def _die_with_parent() -> None:
    """Ask the kernel to SIGTERM the child if its parent dies (no orphans, even on SIGKILL)."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:  # not Linux: best effort only
        pass


def spawn(
    cmd: Sequence[str],
    env: Mapping[str, str] | None = None,
    stdout: int | object = subprocess.PIPE,
) -> subprocess.Popen:
    """Start `cmd` in its own session (so signals reach only what we send) with merged output."""
    return subprocess.Popen(
        list(cmd),
        env=dict(env) if env is not None else None,
        stdin=subprocess.DEVNULL,
        stdout=stdout,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        preexec_fn=_die_with_parent,
        text=True,
        bufsize=1,
    )


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)
    except ProcessLookupError:
        pass


def stop(procs: Sequence[subprocess.Popen], grace_s: float = 5.0, term_s: float = 2.0) -> None:
    """Stop processes like `ros2 launch` does: SIGINT, then SIGTERM, then SIGKILL.

    Signals go to each child's whole process group, so grandchildren go too.
    """

    live = [p for p in procs if p.poll() is None]
    for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, term_s), (signal.SIGKILL, 2.0)):
        if not live:
            break
        for p in live:
            _signal_group(p, sig)
        deadline = time.monotonic() + wait_s
        while live and time.monotonic() < deadline:
            live = [p for p in live if p.poll() is None]
            if live:
                time.sleep(0.02)
    for p in procs:  # reap, and make sure nothing of the group survives the leader
        try:
            p.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            pass
        _signal_group(p, signal.SIGKILL)


LOCK_DIR = Path(os.environ.get("HAPTIC_GLANCE_LOCK_DIR", "/tmp/haptic_glance_domains"))


class DomainLease:
    """An exclusive ROS_DOMAIN_ID (1..232) for this process until released (a flock, so a
    crashed holder frees it): parallel test runs and collectors never share a domain."""

    def __init__(self) -> None:
        LOCK_DIR.mkdir(parents=True, exist_ok=True)
        ids = list(range(1, MAX_DOMAIN_ID + 1))
        random.Random(os.getpid() ^ time.monotonic_ns()).shuffle(ids)
        for domain_id in ids:
            fd = os.open(LOCK_DIR / f"{domain_id}.lock", os.O_CREAT | os.O_RDWR, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            self.domain_id, self._fd = domain_id, fd
            return
        raise RuntimeError("all ROS domain ids 1..232 are leased on this host")

    def release(self) -> None:
        os.close(self._fd)
