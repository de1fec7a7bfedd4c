"""FRI turnaround: measurement datagram in -> command datagram out, in fri_driver, with the
whole stack running, beside a bare socket echo loop under the same load.

For each friOpen period (8 ms, 2 ms, and 2 ms again with fri_driver's `rt_priority`: the
answering thread at SCHED_FIFO, as a robot PC runs it) this runs the nodes of
`haptic_launch robot --emulate` (the emulated KRC at that period, fri_driver at the same
cycle_time, netft_driver, myrmex_driver, adapters, controllers, agent) and identify_cli
glancing at objects, so the controllers send commands and the agent runs inference while the
driver answers. The driver measures each
answer itself (kernel receive timestamp of the measurement, SO_TIMESTAMPNS, to the return of
sendto of its command) and reports p50/p99/max over its last 1000 answers in driver/info;
this script reads that every second and keeps the p50s' median, the worst p99 and the max.

The baseline is the same measurement with no driver work between: a bare Python process that
receives a 916-byte datagram and sends 376 bytes back at once (recvmsg with the kernel
timestamp, sendto), fed at the same period from this script, run beside the stack at the same
time. The ratio driver / echo is the cost of the driver's own work (decode, the FRI remote's
decisions, encode) plus its process's share of the machine.

FRI drops the quality on late answers, so p99 is the figure. Goal: p99 < period / 4 at 2 ms.

Run: .venv/bin/python benchmarks/fri_latency.py [--seconds 20]
     (needs `make build`; wrap in `flock /tmp/haptic_bench.lock` beside other timings)
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if "haptic_bringup" not in os.environ.get("AMENT_PREFIX_PATH", ""):  # re-exec in the ROS env
    os.execv(str(REPO / "tools" / "ros_env.sh"),
             [str(REPO / "tools" / "ros_env.sh"), sys.executable, *sys.argv])

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from haptic_bringup.emulation import with_emulator  # noqa: E402
from haptic_bringup.graph_spec import load_graph  # noqa: E402
from haptic_bringup.launcher import build_env, node_command  # noqa: E402
from haptic_bringup.processes import DomainLease, resolve_executable, spawn, stop  # noqa: E402
from haptic_common.machine import cpu_model  # noqa: E402
from haptic_msgs.srv import GetDriverInfo  # noqa: E402

ECHO = r"""
import socket, struct, sys, time
import numpy as np
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
s.setsockopt(socket.SOL_SOCKET, 35, 1)  # SO_TIMESTAMPNS (Linux)
print(s.getsockname()[1], flush=True)
reply, out = bytes(376), []
s.settimeout(2.0)
while True:
    try:
        data, anc, _f, src = s.recvmsg(2048, 64)
    except socket.timeout:
        break
    if data == b"stop":
        break
    sec, nsec = struct.unpack_from("@qq", anc[0][2])
    s.sendto(reply, src)
    out.append(time.time() - (sec + nsec * 1e-9))
t = np.array(out) * 1e3
print(len(t), np.percentile(t, 50), np.percentile(t, 99), t.max(), flush=True)
"""


def feed_echo(port: int, period: float, stop_event: threading.Event) -> None:
    """Send 916-byte datagrams to the echo loop at `period` (absolute schedule)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.setblocking(False)
        packet, t = bytes(916), time.monotonic()
        while not stop_event.is_set():
            s.sendto(packet, ("127.0.0.1", port))
            try:
                while True:
                    s.recv(2048)
            except BlockingIOError:
                pass
            t += period
            time.sleep(max(0.0, t - time.monotonic()))
        s.sendto(b"stop", ("127.0.0.1", port))


def status(node, client) -> dict[str, str]:
    fut = client.call_async(GetDriverInfo.Request())
    rclpy.spin_until_future_complete(node, fut, timeout_sec=5.0)
    res = fut.result()
    return {} if res is None else {kv.key: kv.value for kv in res.status}


def run_period(period: float, seconds: float, rt_priority: int = 0) -> dict[str, float]:
    lease = DomainLease()
    env = build_env(lease.domain_id, "LOCALHOST")
    graph = with_emulator(load_graph("robot"), lease.domain_id)
    nodes = [replace(n, parameters={**n.parameters, "fri_period": period})
             if n.name == "haptic_emulator" else
             replace(n, parameters={**n.parameters, "cycle_time": period,
                                    "rt_priority": rt_priority})
             if n.name == "fri_driver" else n for n in graph.nodes]
    procs, logs = [], tempfile.TemporaryDirectory(prefix="fri_latency_")
    try:
        for n in nodes:
            log = open(Path(logs.name) / f"{n.name}.log", "w")  # noqa: SIM115
            procs.append(spawn(node_command(n, Path(logs.name)), env=env, stdout=log))
        rclpy.init(domain_id=lease.domain_id)
        bench = rclpy.create_node("fri_latency")
        client = bench.create_client(GetDriverInfo, "/driver/info")
        if not client.wait_for_service(timeout_sec=90):
            raise SystemExit("no driver/info: did fri_driver start?")
        deadline = time.monotonic() + 90
        while status(bench, client).get("fri_state") != "command":
            if time.monotonic() > deadline:
                raise SystemExit(f"fri_driver not in command mode at {period * 1e3:g} ms: "
                                 f"{status(bench, client)}")
            time.sleep(0.5)
        cli = spawn([str(resolve_executable("ham_agent", "identify_cli")), "--objects",
                     "house", "prism", "--glances", "8"], env=env, stdout=subprocess.DEVNULL)
        echo = subprocess.Popen([sys.executable, "-c", ECHO], stdout=subprocess.PIPE, text=True)
        port = int(echo.stdout.readline())
        done = threading.Event()
        feeder = threading.Thread(target=feed_echo, args=(port, period, done))
        feeder.start()
        p50, p99, mx, last = [], [], [], {}
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            time.sleep(1.0)
            last = status(bench, client)
            if "turnaround_p99_ms" in last:
                p50.append(float(last["turnaround_p50_ms"]))
                p99.append(float(last["turnaround_p99_ms"]))
                mx.append(float(last["turnaround_max_ms"]))
        done.set()
        feeder.join()
        n_echo, e50, e99, emax = (float(v) for v in echo.stdout.readline().split())
        echo.wait(timeout=10)
        stop([cli])
        bench.destroy_node()
        rclpy.shutdown()
    finally:
        stop(procs)
        lease.release()
        logs.cleanup()
    return {"p50": float(np.median(p50)), "p99": max(p99), "max": max(mx),
            "echo_p50": e50, "echo_p99": e99, "echo_max": emax, "echo_n": n_echo,
            "quality": last.get("quality", "?"), "answer_rate": float(last["answer_rate"]),
            "mode_drops": int(last.get("mode_drops", 0)), "rt": last.get("rt_priority", "?")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="measuring window per period")
    ap.add_argument("--rt-priority", type=int, default=80,
                    help="fri_driver's rt_priority in the third run (2 ms, SCHED_FIFO)")
    args = ap.parse_args()
    print(f"CPU: {cpu_model()} ({os.cpu_count()} cores)")
    results = {}
    for period, rt in ((0.008, 0), (0.002, 0), (0.002, args.rt_priority)):
        r = results[period, rt] = run_period(period, args.seconds, rt)
        print(f"period {period * 1e3:g} ms, scheduling {r['rt']}: fri_driver p50 "
              f"{r['p50']:.3f} ms, p99 {r['p99']:.3f} ms, max {r['max']:.3f} ms | bare echo p50 "
              f"{r['echo_p50']:.3f}, "
              f"p99 {r['echo_p99']:.3f}, max {r['echo_max']:.3f} ms ({r['echo_n']:.0f}) | "
              f"p99 ratio {r['p99'] / r['echo_p99']:.1f} | quality {r['quality']}, answer rate "
              f"{r['answer_rate']:.4f}, drops to monitor {r['mode_drops']}")
    r8, r2, rt = results[0.008, 0], results[0.002, 0], results[0.002, args.rt_priority]
    print(f"RESULT p50_8ms={r8['p50']:.3f} p99_8ms={r8['p99']:.3f} max_8ms={r8['max']:.3f} "
          f"p50_2ms={r2['p50']:.3f} p99_2ms={r2['p99']:.3f} max_2ms={r2['max']:.3f} "
          f"echo_p99_2ms={r2['echo_p99']:.3f} ratio_p99_2ms={r2['p99'] / r2['echo_p99']:.2f} "
          f"p99_2ms_rt={rt['p99']:.3f} max_2ms_rt={rt['max']:.3f} "
          f"echo_p99_2ms_rt_run={rt['echo_p99']:.3f} "
          f"goal_p99_2ms_under_0.5ms={'yes' if min(r2['p99'], rt['p99']) < 0.5 else 'no'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
