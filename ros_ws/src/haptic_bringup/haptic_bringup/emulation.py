"""`haptic_launch GRAPH --emulate`: a real-device graph run against the wire-level emulators.

The graph's `role: device` nodes (the real drivers: fri_driver, netft_driver, myrmex_driver)
stay as they are, real code on real sockets and a real tty; only their addresses change, to a
`haptic_emulator` process started first (haptic_emulators: one MuJoCo world serving a KRC over
FRI, a Net F/T over RDT and a Myrmex on a pty). Ports follow the ROS domain, as DDS's do, so
two emulated graphs on one machine (tests, in their own domains) never share a port:

    FRI  20000 + 10 d      RDT  20001 + 10 d      HTTP  20002 + 10 d
    Myrmex  /tmp/haptic_myrmex_<d>  (a symlink to the pty, as a udev rule's would be)
"""

from __future__ import annotations

from dataclasses import replace

from .graph_spec import GraphError, GraphSpec, NodeSpec, share_dir

PORT_BASE = 20000
# s the drivers wait for their device: the emulator builds its MuJoCo world first (seconds on
# a loaded 2-core machine), while a real box or KRC is up before the stack starts
START_TIMEOUT_S = 60.0
EMULATOR = "haptic_emulator"


def endpoints(domain_id: int) -> dict[str, object]:
    """Where the emulated devices listen for ROS domain `domain_id`."""
    base = PORT_BASE + 10 * int(domain_id)
    return {"address": "127.0.0.1", "fri_port": base, "rdt_port": base + 1,
            "http_port": base + 2, "myrmex_link": f"/tmp/haptic_myrmex_{int(domain_id)}"}


def _driver_parameters(executable: str, e: dict[str, object]) -> dict[str, object]:
    """Each real driver's parameters that point it at the emulator."""
    table: dict[str, dict[str, object]] = {
        "fri_driver": {"address": e["address"], "port": e["fri_port"],
                       "connect_timeout": START_TIMEOUT_S},
        "netft_driver": {"address": e["address"], "rdt_port": e["rdt_port"],
                         "http_port": e["http_port"], "http_timeout": START_TIMEOUT_S},
        "myrmex_driver": {"device": e["myrmex_link"]},
    }
    if executable not in table:
        raise GraphError(f"--emulate: no emulator for the device driver '{executable}' "
                         f"(emulated: {sorted(table)})")
    return table[executable]


def with_emulator(graph: GraphSpec, domain_id: int) -> GraphSpec:
    """`graph` with the emulator first and its `role: device` nodes pointed at it."""
    devices = [n for n in graph.nodes if n.role == "device"]
    if not devices:
        raise GraphError(f"{graph.path}: --emulate needs nodes with 'role: device' (the real "
                         "drivers), found none")
    e = endpoints(domain_id)
    common = tuple(p for p in graph.nodes[0].params if "haptic_bringup" in str(p))
    emulator = NodeSpec(
        name=EMULATOR, package="haptic_emulators", executable="haptic_emulator",
        params=(*common, share_dir("haptic_emulators") / "config/emulator.yaml"),
        parameters={"address": e["address"], "fri_remote_port": e["fri_port"],
                    "netft_rdt_port": e["rdt_port"], "netft_http_port": e["http_port"],
                    "myrmex_link": e["myrmex_link"]},
        role="emulator")
    nodes = [replace(n, parameters={**n.parameters,
                                    **_driver_parameters(n.executable or "", e)})
             if n.role == "device" else n for n in graph.nodes]
    return GraphSpec(path=graph.path, description=f"{graph.description} [emulated devices]",
                     nodes=(emulator, *nodes))
