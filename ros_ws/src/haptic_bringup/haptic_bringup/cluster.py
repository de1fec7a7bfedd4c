"""Robot stacks over a Ray cluster: `--ray ADDRESS` of collect_dataset and ham_online_eval.

    connect("auto")                       # the cluster `ray start` made on this machine
    stacks = start_stacks(graph, n, logs) # one RobotStack actor each, spread over the nodes
    run_items(stacks, items, call, on_result, total, unit, tool)   # work, retried on loss
    stop_stacks(stacks)

Each stack is a `RobotStack` (haptic_bringup.robot_stack) in a Ray actor: its graph in a leased
ROS domain on the actor's node, localhost discovery, so stacks on different nodes or in
different domains never see each other. Every node must have the workspace built and its
ROS environment in the environment `ray start` ran in (`tools/ros_env.sh ray start ...`):
an actor on a node without it fails with WorkspaceMissing, reported as such.

Work is dealt like `--workers N` deals it (item k to stack k mod N, each stack's items in
order), so a run over Ray gives a local run's results; the items of a stack that dies (its
node lost, its graph gone) go round-robin to the stacks left, and an item is reported once,
from the call that finished it. Nothing is written on the workers' machines but their logs.
"""

from __future__ import annotations

import contextlib
import signal
import sys
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from haptic_common.ray_cluster import LOOPBACK_ENV as LOOPBACK_ENV
from haptic_common.ray_cluster import ClusterError as ClusterError
from haptic_common.ray_cluster import connect as connect

from .robot_stack import RobotStack

# Ray CPUs a stack reserves: one a stack, so `ray start --num-cpus` is the stacks a node runs
# (a stack alone used 1.6-1.8 of 2 cores: docs/results.md, "Recording throughput"; docs/cluster.md)
STACK_CPUS = 1.0
READY_S = 120.0  # s for a stack to come up (graph start + discovery) before it is given up
POLL_S = 0.2  # s between looks at the calls in flight
# LOOPBACK_ENV, ClusterError and connect live in haptic_common.ray_cluster (ham_train
# --ray joins clusters too); kept importable from here


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """While active, SIGTERM raises KeyboardInterrupt as Ctrl-C does: a driver stopped either
    way stops its stacks and keeps what was finished (run_items returns 130)."""
    def on_term(_signum, _frame) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, on_term)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def room() -> int:
    """How many stacks the cluster's free CPUs hold."""
    import ray

    return int(ray.available_resources().get("CPU", 0.0) // STACK_CPUS)


class RayRobotStack(RobotStack):
    """A RobotStack that also names the Ray node it runs on."""

    def info(self) -> dict[str, Any]:
        import ray

        ctx = ray.get_runtime_context()
        return {**super().info(), "node_id": ctx.get_node_id(),
                "node_ip": ray.util.get_node_ip_address()}


@dataclass
class Stack:
    """A RobotStack actor and what the scheduler knows of it."""

    k: int
    actor: Any
    info: dict[str, Any] = field(default_factory=dict)
    queue: deque = field(default_factory=deque)
    running: tuple[Any, Any] | None = None  # (item, object ref)
    glances_ref: Any = None
    glances: int = 0
    dead: str = ""


def start_stacks(graph: str, n: int, logs: str, timeout: float = 90.0,
                 tool: str = "haptic") -> list[Stack]:
    """`n` RobotStack actors spread over the cluster's nodes, each up and answering; a
    ClusterError if the cluster has no room for `n` or a node lacks the workspace."""
    import ray

    free = room()
    if n > free:
        cpus = ray.cluster_resources().get("CPU", 0.0)
        raise ClusterError(f"the cluster has room for {free} robot stack(s) ({cpus:g} CPUs, "
                           f"{STACK_CPUS:g} per stack, some may be taken): asked for {n}; "
                           "pass fewer --workers or add nodes")
    # max_concurrency 2: a progress poll answers while a row or identification runs
    actor_cls = ray.remote(num_cpus=STACK_CPUS, max_concurrency=2,
                           max_restarts=0)(RayRobotStack)
    stacks = [Stack(k, actor_cls.options(scheduling_strategy="SPREAD").remote(
        graph, logs, f"{tool}_stack{k}", timeout)) for k in range(n)]
    refs = {s.actor.info.remote(): s for s in stacks}
    try:
        ready, _ = ray.wait(list(refs), num_returns=len(refs), timeout=READY_S)
        for ref in refs:
            if ref not in ready:
                raise ClusterError(f"robot stack {refs[ref].k} did not come up in {READY_S:g} s")
            refs[ref].info = ray.get(ref)
    except ray.exceptions.RayActorError as exc:
        stop_stacks(stacks)
        raise ClusterError(f"a robot stack failed to start: {_cause(exc)}") from None
    except ClusterError:
        stop_stacks(stacks)
        raise
    return stacks


def _cause(exc: BaseException) -> str:
    """The message of the error a Ray call hides behind its own wrapper."""
    cause = getattr(exc, "cause", None) or getattr(exc, "error_msg", None) or exc
    text = str(cause).strip()
    for marker in ("WorkspaceMissing: ", "StackFailure: "):
        if marker in text:
            return text[text.rindex(marker):]
    return text.splitlines()[-1] if text else type(exc).__name__


def stop_stacks(stacks: Sequence[Stack]) -> None:
    """Each live stack stops its graph and frees its domain; then its actor is ended."""
    import ray

    refs = [s.actor.stop.remote() for s in stacks if not s.dead]
    if refs:
        ray.wait(refs, num_returns=len(refs), timeout=20.0)
    for s in stacks:
        ray.kill(s.actor, no_restart=True)


def run_items(stacks: list[Stack], items: Sequence[Any],
              call: Callable[[Any, Any], Any], on_result: Callable[[Any, Any], None],
              total: int, unit: str, tool: str, per_item: Callable[[Any], int] | None = None,
              log: Callable[[str], None] | None = None, progress: bool = True) -> int:
    """Run `call(actor, item)` (an object ref) for every item over `stacks`; `on_result(item,
    result)` once per item, in this process. A stack whose call fails (its node lost, its graph
    gone) is dropped and its items go to the others; 1 once no stack is left, 130 on Ctrl-C,
    else 0. One progress bar of `total` `unit`s: the stacks' live glance counters."""
    import ray
    from tqdm import tqdm

    say = log or (lambda text: print(f"{tool}: {text}", file=sys.stderr, flush=True))
    live = [s for s in stacks if not s.dead]  # stacks lost in an earlier call stay lost
    if not live:
        say("no robot stack is left; rerun to resume")
        return 1
    for i, item in enumerate(items):
        live[i % len(live)].queue.append(item)
    finished = 0  # glances of the items already reported
    bar = tqdm(total=total, unit=unit, smoothing=0.05, dynamic_ncols=True,
               disable=not progress)
    try:
        while True:
            live = [s for s in stacks if not s.dead]
            for s in live:
                if s.running is None and s.queue:
                    item = s.queue.popleft()
                    s.running = (item, call(s.actor, item))
            busy = [s for s in live if s.running is not None]
            if not busy:
                if any(s.queue for s in stacks):
                    say("every robot stack is lost; what was finished is kept, rerun to "
                        "resume")
                    return 1
                break
            done, _ = ray.wait([s.running[1] for s in busy], num_returns=1, timeout=POLL_S)
            for s in busy:
                if s.running[1] not in done:
                    continue
                item, ref = s.running
                s.running = None
                try:
                    result = ray.get(ref)
                except (ray.exceptions.RayActorError, ray.exceptions.RayTaskError) as exc:
                    _lose(s, item, stacks, _cause(exc), say)
                    continue
                on_result(item, result)
                finished += per_item(item) if per_item else 1
                s.glances = 0
                s.glances_ref = None
            bar.update(min(total, finished + _live_glances(live)) - bar.n)
    except KeyboardInterrupt:
        bar.close()
        say("interrupted; what was finished is kept, rerun to resume")
        return 130
    bar.update(total - bar.n if finished >= total else 0)
    bar.close()
    return 0


def _lose(s: Stack, item: Any, stacks: list[Stack], why: str, say) -> None:
    """Stack `s` failed on `item`: drop it, deal its items to the others."""
    s.dead = why
    where = f"{s.info.get('host', '?')} (log {s.info.get('graph_log', '?')})"
    left = [t for t in stacks if not t.dead]
    orphans = [item, *s.queue]
    s.queue.clear()
    say(f"robot stack {s.k} on {where} lost: {why.splitlines()[0] if why else 'no reason'}; "
        f"{len(orphans)} item(s) go to the {len(left)} stack(s) left")
    for i, it in enumerate(orphans):
        if left:
            left[i % len(left)].queue.append(it)
        else:
            s.queue.append(it)


def _live_glances(stacks: Sequence[Stack]) -> int:
    """Glances of the items in flight (polled, never waited for)."""
    import ray

    n = 0
    for s in stacks:
        if s.running is None:
            continue
        if s.glances_ref is not None:
            ready, _ = ray.wait([s.glances_ref], timeout=0)
            if ready:
                try:
                    s.glances = ray.get(s.glances_ref)
                except ray.exceptions.RayError:
                    pass
                s.glances_ref = None
        if s.glances_ref is None:
            s.glances_ref = s.actor.glances_done.remote()
        n += s.glances
    return n

