"""Robot stacks side by side for the drivers that run many glances (`collect_dataset`,
`ham_online_eval`): per worker a graph (`haptic_launch GRAPH`) and one client process in a leased
ROS domain, the client's protocol lines read on a thread, one progress bar over all of them."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path


class StackWorker:
    """`haptic_launch graph` and `client` in a leased ROS domain (localhost discovery). The
    client's stdout lines go to `on_line` (a subclass's protocol: it returns True for a line it
    took); the others, and the graph's output, to `logs/worker<k>_*.log`."""

    def __init__(self, k: int, graph: str, client: Sequence[str], logs: Path) -> None:
        from .processes import DomainLease, resolve_executable, spawn

        self.k = k
        self.lease = DomainLease()
        env = {**os.environ, "ROS_DOMAIN_ID": str(self.lease.domain_id),
               "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONUNBUFFERED": "1",
               "RCUTILS_COLORIZED_OUTPUT": "0"}
        logs.mkdir(parents=True, exist_ok=True)
        self.graph_log = open(logs / f"worker{k}_graph.log", "a")  # noqa: SIM115
        self.graph = spawn([str(resolve_executable("haptic_bringup", "haptic_launch")), graph],
                           env=env, stdout=self.graph_log)
        self.log_path = logs / f"worker{k}_client.log"
        self.proc = spawn(list(client), env=env)
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def on_line(self, line: str) -> bool:
        return False

    def _read(self) -> None:
        with open(self.log_path, "a") as log:
            for line in self.proc.stdout:
                if not self.on_line(line):
                    log.write(line)
                    log.flush()

    def stop(self) -> None:
        from .processes import stop

        stop([self.proc, self.graph], grace_s=5.0)
        self.thread.join(timeout=2.0)
        self.graph_log.close()
        self.lease.release()


def run_stacks(make: Callable[[int], StackWorker], n: int, total: int,
               done: Callable[[], int], tool: str, unit: str, kept: str) -> int:
    """Start `n` workers (`make(k)`), show a progress bar of `done()` out of `total` until every
    client exits 0 (0), one fails (1: its log's tail printed, saying `kept`) or SIGINT/SIGTERM
    arrives (130); every worker is stopped in the end."""
    from tqdm import tqdm

    stacks: list[StackWorker] = []
    stop_reason: list[str] = []

    def on_signal(signum, _frame) -> None:
        stop_reason.append(signal.Signals(signum).name)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        for k in range(n):
            stacks.append(make(k))
        bar = tqdm(total=total, unit=unit, smoothing=0.05, dynamic_ncols=True)
        while not stop_reason:
            bar.update(done() - bar.n)
            codes = [w.proc.poll() for w in stacks]
            failed = [w for w, c in zip(stacks, codes, strict=True) if c not in (None, 0)]
            if failed:
                w = failed[0]
                tail = w.log_path.read_text()[-2000:] if w.log_path.exists() else ""
                bar.close()
                print(f"{tool}: worker {w.k} failed (exit {w.proc.returncode}); {kept}, rerun "
                      f"to resume. Log {w.log_path}:\n{tail}", file=sys.stderr)
                return 1
            if all(c == 0 for c in codes):
                for w in stacks:
                    w.thread.join(timeout=5.0)  # the last protocol lines
                break
            time.sleep(0.2)
        bar.update(done() - bar.n)
        bar.close()
        if stop_reason:
            print(f"{tool}: {stop_reason[0]}: stopped; rerun the same command to resume",
                  file=sys.stderr)
            return 130
        return 0
    finally:
        for w in stacks:
            w.stop()
        for s, h in old.items():
            signal.signal(s, h)
