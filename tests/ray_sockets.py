"""The TCP sockets of one Ray cluster's processes on this machine, read from /proc (no psutil,
no ss): the processes whose command line names the cluster's session, their descendants (the
workers, the actors and what those start) and any extra roots given (a driver)."""

from __future__ import annotations

import ipaddress
import os
from pathlib import Path


def _processes() -> dict[int, tuple[int, str]]:
    """pid -> (parent pid, command line)."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        out[int(d.name)] = (ppid, cmd)
    return out


def cluster_pids(session: str, roots: tuple[int, ...] = ()) -> set[int]:
    procs = _processes()
    pids = {p for p, (_, cmd) in procs.items() if session in cmd} | set(roots)
    grew = True
    while grew:
        more = {p for p, (pp, _) in procs.items() if pp in pids and p not in pids}
        pids |= more
        grew = bool(more)
    return pids


def _inodes(pid: int) -> set[str]:
    out = set()
    try:
        for fd in os.listdir(f"/proc/{pid}/fd"):
            try:
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if target.startswith("socket:["):
                out.add(target[8:-1])
    except OSError:
        pass
    return out


def _addr(hexaddr: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address:
    ip = hexaddr.split(":")[0]
    if len(ip) == 8:
        return ipaddress.IPv4Address(bytes.fromhex(ip)[::-1])
    words = bytes.fromhex(ip)
    return ipaddress.IPv6Address(b"".join(words[i:i + 4][::-1] for i in range(0, 16, 4)))


def _loopback(a: ipaddress.IPv4Address | ipaddress.IPv6Address, listening: bool) -> bool:
    if isinstance(a, ipaddress.IPv6Address) and a.ipv4_mapped is not None:
        a = a.ipv4_mapped
    return a.is_loopback or (not listening and a.is_unspecified)


def ray_sockets(session: str, roots: tuple[int, ...] = ()) -> list[tuple[int, str, str, str]]:
    """(pid, state, local, remote) of every TCP socket the cluster's processes hold."""
    by_inode = {}
    for pid in cluster_pids(session, roots):
        for ino in _inodes(pid):
            by_inode[ino] = pid
    rows = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            f = line.split()
            if f[9] in by_inode:
                state = "LISTEN" if f[3] == "0A" else f[3]
                rows.append((by_inode[f[9]], state, f[1], f[2]))
    return rows


def ray_sockets_off_loopback(session: str, roots: tuple[int, ...] = ()) -> list[str]:
    """Every such socket listening on, or connected to, an address outside 127.0.0.0/8."""
    bad = []
    for pid, state, local, remote in ray_sockets(session, roots):
        la, ra = _addr(local), _addr(remote)
        if not _loopback(la, state == "LISTEN") or not _loopback(ra, False):
            bad.append(f"pid {pid} {state} {la}:{int(local.split(':')[1], 16)} -> {ra}")
    return bad
