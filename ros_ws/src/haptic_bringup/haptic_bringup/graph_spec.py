"""Graph files: which nodes to start, with which parameters, as separate processes.

A graph file (YAML) is the one description of a node graph; the launcher (`haptic_launch`) and
the apt-ROS launch files (`launch/*.launch.py`) both read it, so they cannot drift apart::

    description: what this graph does
    params: [pkg://haptic_bringup/config/common.yaml]   # given to every node, first
    nodes:
      - name: haptic_sim            # node name (remaps __node)
        package: haptic_sim         # installed as <prefix>/lib/<package>/<executable>
        executable: sim_node
        params: [pkg://haptic_sim/config/sim.yaml]      # then these, later files win
        parameters: {real_time_factor: 1.0}             # then these single overrides
        args: [--verbose]           # command-line arguments before --ros-args
        on_exit: fail               # fail (default): the graph fails if it exits;
                                    # shutdown: its clean exit ends the whole graph with 0;
                                    # done: a clean exit is its job done, others fail
        role: driver                # the robot driver: `haptic_launch --driver sim|mock|
                                    # external` swaps it (select_driver); role: device: a
                                    # real device driver (`--emulate`: haptic_bringup.
                                    # emulation); role: recorder
                                    # starts first and stops last (`--record`, with_recorder)
      - name: driver
        cmd: [python3, /path/to/driver.py]              # any command instead of package/exe

Paths are `pkg://<package>/<path in its share dir>`, absolute, or relative to the graph file.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml

ON_EXIT = ("fail", "shutdown", "done")
GRAPH_KEYS = ("description", "params", "nodes")
NODE_KEYS = ("name", "package", "executable", "cmd", "args", "params", "parameters",
             "remappings", "env", "on_exit", "role")
DRIVERS = ("graph", "sim", "mock", "external")
CONTRACT_TOPICS = ("joint_states", "ft_sensor/wrench", "tactile/image")


class GraphError(ValueError):
    """A graph file is missing or malformed."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of a graph."""

    name: str
    package: str | None = None
    executable: str | None = None
    cmd: tuple[str, ...] = ()
    args: tuple[str, ...] = ()
    params: tuple[Path, ...] = ()
    parameters: dict[str, object] = field(default_factory=dict)
    remappings: dict[str, str] = field(default_factory=dict)
    env: dict[str, str] = field(default_factory=dict)
    on_exit: str = "fail"
    role: str = ""


@dataclass(frozen=True)
class GraphSpec:
    """A node graph loaded from a graph file."""

    path: Path
    description: str
    nodes: tuple[NodeSpec, ...]


def share_dir(package: str) -> Path:
    """The installed share directory of `package` (ament index, from AMENT_PREFIX_PATH)."""
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        marker = Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / package
        if prefix and marker.exists():
            return Path(prefix) / "share" / package
    raise GraphError(f"package '{package}' is not installed in any prefix on AMENT_PREFIX_PATH")


def resolve_path(ref: str, base: Path) -> Path:
    """Resolve `pkg://pkg/rel`, absolute or graph-relative paths; the file must exist."""
    if ref.startswith("pkg://"):
        package, _, rel = ref[len("pkg://") :].partition("/")
        path = share_dir(package) / rel
    else:
        path = Path(os.path.expanduser(ref))
        if not path.is_absolute():
            path = base / path
    if not path.is_file():
        raise GraphError(f"file not found: {ref} (resolved to {path})")
    return path


def find_graph(name_or_path: str) -> Path:
    """A graph by file path, or by name in haptic_bringup's installed `graphs/` directory."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise GraphError(f"graph file not found: {path}")
        return path.resolve()
    candidate = share_dir("haptic_bringup") / "graphs" / f"{name_or_path}.yaml"
    if not candidate.is_file():
        known = sorted(p.stem for p in candidate.parent.glob("*.yaml"))
        raise GraphError(f"unknown graph '{name_or_path}'; installed graphs: {', '.join(known)}")
    return candidate


def _strings(value: object, what: str) -> list[str]:
    if value is None:
        return []
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise GraphError(f"{what} must be a list of strings, got {value!r}")
    return value


def _known_keys(raw: dict, known: tuple[str, ...], where: str) -> None:
    """A typo (`paramters:`) would silently drop what it holds: an unknown key is an error."""
    unknown = sorted(str(k) for k in raw if k not in known)
    if unknown:
        raise GraphError(f"{where}: unknown key(s) {unknown}; known: {list(known)}")


def load_graph(name_or_path: str) -> GraphSpec:
    """Load and validate a graph file; every error names the file and the node."""
    path = find_graph(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise GraphError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict) or not isinstance(data.get("nodes"), list) or not data["nodes"]:
        raise GraphError(f"{path}: needs a non-empty 'nodes' list")
    _known_keys(data, GRAPH_KEYS, f"{path}")
    if not isinstance(data.get("description", ""), str):
        raise GraphError(f"{path}: 'description' must be a string")
    base = path.parent
    common = [resolve_path(p, base) for p in _strings(data.get("params"), f"{path}: params")]
    nodes: list[NodeSpec] = []
    for i, raw in enumerate(data["nodes"]):
        where = f"{path}: nodes[{i}]"
        if not isinstance(raw, dict) or not isinstance(raw.get("name"), str):
            raise GraphError(f"{where}: each node needs a 'name'")
        where = f"{path}: node '{raw['name']}'"
        _known_keys(raw, NODE_KEYS, where)
        for key in ("package", "executable", "role"):
            if not isinstance(raw.get(key, ""), str):
                raise GraphError(f"{where}: '{key}' must be a string, got {raw[key]!r}")
        has_exe = "package" in raw or "executable" in raw
        if has_exe == ("cmd" in raw):
            raise GraphError(f"{where}: give either package+executable or cmd")
        if has_exe and not (isinstance(raw.get("package"), str) and raw.get("executable")):
            raise GraphError(f"{where}: needs both 'package' and 'executable'")
        on_exit = raw.get("on_exit", "fail")
        if on_exit not in ON_EXIT:
            raise GraphError(f"{where}: on_exit must be one of {ON_EXIT}, got {on_exit!r}")
        for key in ("parameters", "remappings", "env"):
            if not isinstance(raw.get(key, {}), dict):
                raise GraphError(f"{where}: '{key}' must be a mapping")
        nodes.append(
            NodeSpec(
                name=raw["name"],
                package=raw.get("package"),
                executable=raw.get("executable"),
                cmd=tuple(_strings(raw.get("cmd"), f"{where}: cmd")),
                args=tuple(_strings(raw.get("args"), f"{where}: args")),
                params=tuple(common)
                + tuple(resolve_path(p, base) for p in _strings(raw.get("params"), where)),
                parameters=dict(raw.get("parameters", {})),
                remappings={str(k): str(v) for k, v in raw.get("remappings", {}).items()},
                env={str(k): str(v) for k, v in raw.get("env", {}).items()},
                on_exit=on_exit,
                role=str(raw.get("role", "")),
            )
        )
    names = [n.name for n in nodes]
    if len(set(names)) != len(names):
        raise GraphError(f"{path}: node names must be unique, got {names}")
    return GraphSpec(path=path, description=str(data.get("description", "")), nodes=tuple(nodes))


def select_driver(graph: GraphSpec, driver: str) -> GraphSpec:
    """The graph with its `role: driver` node swapped: `sim` (the MuJoCo sim), `mock` (the
    physics-free mock driver), `external` (none: a driver you run, e.g. on the robot; a
    `wait_for_driver` node fails the graph naming the first contract topic without data), or
    `graph` (as written). The replaced node's `parameters` (e.g. lockstep) and remappings stay.
    """
    if driver not in DRIVERS:
        raise GraphError(f"driver must be one of {DRIVERS}, got {driver!r}")
    if driver == "graph":
        return graph
    drivers = [n for n in graph.nodes if n.role == "driver"]
    if len(drivers) != 1:
        raise GraphError(f"{graph.path}: --driver {driver} needs exactly one node with "
                         f"'role: driver', found {len(drivers)}")
    old = drivers[0]
    common = tuple(p for p in old.params if "haptic_bringup" in str(p))
    if driver == "external":
        new = NodeSpec(name="wait_for_driver", package="haptic_bringup",
                       executable="wait_for_driver", params=common,
                       remappings=dict(old.remappings), on_exit="done")
    else:
        pkg, exe, cfg = {"sim": ("haptic_sim", "sim_node", "config/sim.yaml"),
                         "mock": ("haptic_drivers", "mock_driver", "config/mock_driver.yaml")
                         }[driver]
        name = {"sim": "haptic_sim", "mock": "mock_driver"}[driver]
        keep = {k: v for k, v in old.parameters.items() if k in ("lockstep", "seed")}
        new = NodeSpec(name=name, package=pkg, executable=exe,
                       params=(*common, share_dir(pkg) / cfg), parameters=keep,
                       remappings=dict(old.remappings), role="driver")
    nodes = tuple(new if n is old else n for n in graph.nodes)
    return GraphSpec(path=graph.path, description=f"{graph.description} [driver: {driver}]",
                     nodes=nodes)


RECORDER = "bag_recorder"


def with_recorder(graph: GraphSpec, bag: Path, args: tuple[str, ...] = ()) -> GraphSpec:
    """`graph` with a bag recorder (haptic_bag `bag_record`) writing `bag`: started first, so
    it is listening when the others come up, and stopped last, so it hears their last words."""
    if any(n.role == "recorder" for n in graph.nodes):
        raise GraphError(f"{graph.path}: already has a recorder node")
    common = tuple(p for p in graph.nodes[0].params if "haptic_bringup" in str(p)) \
        if graph.nodes else ()
    recorder = NodeSpec(name=RECORDER, package="haptic_bag", executable="bag_record",
                        args=("-o", str(bag), *args), params=common, role="recorder")
    return GraphSpec(graph.path, graph.description, (recorder, *graph.nodes))
