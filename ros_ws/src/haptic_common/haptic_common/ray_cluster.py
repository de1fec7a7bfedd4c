"""Joining a Ray cluster as a driver, shared by every `--ray ADDRESS` tool (haptic_bringup's
robot stacks, ham_agent's training tasks): one connect, one error, one loopback setting.

    connect("auto")        # the cluster `ray start` made on this machine
    connect("HEAD:6379")   # another machine's head

Ray is imported only here, when a tool is asked to use it: local runs need none.
"""

from __future__ import annotations

# every Ray connection of a cluster on one machine stays on 127.0.0.1 (Ray otherwise swaps
# 127.0.0.1 for the interface address); set before Ray starts: docs/cluster.md
LOOPBACK_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}


class ClusterError(RuntimeError):
    """The cluster cannot run the job: wrong address, no room, a node without the workspace."""


def connect(address: str) -> None:
    """Join the Ray cluster at `address` ('auto': the one on this machine) as a driver; a
    ClusterError that says what to do if there is none."""
    import ray

    if ray.is_initialized():
        return
    hint = ("start one with `tools/ros_env.sh ray start --head` (docs/cluster.md) or pass the "
            "head's ADDRESS:PORT")
    why = _unreachable(address)  # ray.init retries a dead address for minutes
    if why:
        raise ClusterError(f"no Ray cluster at {address!r} ({why}); {hint}")
    try:
        ray.init(address=address, logging_level="ERROR", log_to_driver=False,
                 include_dashboard=False)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        why = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ClusterError(f"no Ray cluster at {address!r} ({why}); {hint}") from None


def _unreachable(address: str, timeout: float = 3.0) -> str:
    """Why nothing answers at the GCS address that `ray.init(address)` would use ('' if
    something listens there, or if that cannot be told)."""
    import socket

    if address.startswith("ray://"):
        return ""
    try:  # Ray's own reading of the address: RAY_ADDRESS, 'auto', localhost swaps
        from ray._private.services import canonicalize_bootstrap_address_or_die
    except ImportError:
        return ""
    try:
        target = canonicalize_bootstrap_address_or_die(address)
    except ConnectionError as exc:  # 'auto' with none running here
        return str(exc).strip().splitlines()[0]
    except ValueError as exc:
        return str(exc).strip().splitlines()[0] or "not HOST:PORT"
    host, _, port = target.rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            return ""
    except ValueError:
        return f"{target} is not HOST:PORT"
    except OSError as exc:
        return f"nothing answers at {target}: {exc.strerror or exc}"
