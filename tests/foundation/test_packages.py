"""The packages match a robot deployment: nothing but the sim imports the sim, and every
package.xml declares what its code imports and its graphs run."""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

SRC = Path(__file__).resolve().parents[2] / "ros_ws" / "src"
PY_PACKAGES = sorted(p.parent.name for p in SRC.glob("*/setup.py"))
WORKSPACE = {p.parent.name for p in SRC.glob("*/package.xml")}
# Python import -> rosdep key (pip-only packages have none: they must be named in a comment)
ROSDEP = {"numpy": "python3-numpy", "yaml": "python3-yaml", "h5py": "python3-h5py",
          "tqdm": "python3-tqdm", "serial": "python3-serial",
          "matplotlib": "python3-matplotlib", "PIL": "python3-pil"}
PIP_ONLY = {"mujoco", "torch", "rosbags", "mcap", "foxglove", "gymnasium", "ap_gym",
            "sb3_contrib", "stable_baselines3", "ray"}
ROS = {"rclpy", "builtin_interfaces", "std_msgs", "sensor_msgs", "geometry_msgs", "std_srvs",
       "rosgraph_msgs", "action_msgs", "ament_index_python", "diagnostic_msgs"}
# Interface packages a node may need without importing them: the recorder, player and bridge
# load message classes by type name (haptic_common.interfaces.message_class).
INTERFACES = {"haptic_msgs", "tf2_msgs"}
NOT_ON_ROBOT = {"haptic_sim", "haptic_emulators"}  # a robot computer runs without them


def imports_of(package: str) -> set[str]:
    """Top-level modules imported anywhere in a package's Python code (setup.py excluded)."""
    out: set[str] = set()
    for path in (SRC / package / package).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                out |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                out.add(node.module.split(".")[0])
    return out


def declared(package: str) -> tuple[set[str], str]:
    text = (SRC / package / "package.xml").read_text()
    root = ET.fromstring(text)
    deps = {e.text.strip() for tag in ("depend", "exec_depend", "build_depend")
            for e in root.iter(tag) if e.text}
    return deps, text


def graph_packages(package: str) -> set[str]:
    out = set()
    for graph in (SRC / package).glob("graphs/*.yaml"):
        out |= {n["package"] for n in yaml.safe_load(graph.read_text())["nodes"]
                if "package" in n}
    return out


@pytest.mark.parametrize("package", PY_PACKAGES)
def test_package_xml_declares_what_the_code_imports_and_runs(package: str) -> None:
    deps, text = declared(package)
    used = imports_of(package) | graph_packages(package)
    needed = set()
    for mod in used - {package}:
        if mod in WORKSPACE or mod in ROS:
            needed.add(mod)
        elif mod in ROSDEP:
            needed.add(ROSDEP[mod])
        elif mod in PIP_ONLY:
            assert f"{mod} (pip" in text, f"{package}: imports {mod}; say so in a comment"
    assert needed <= deps, f"{package}/package.xml lacks {sorted(needed - deps)}"
    # and declares no workspace package it neither imports nor runs
    unused = {d for d in deps & WORKSPACE if d not in used and d not in INTERFACES}
    assert not unused, f"{package}/package.xml declares unused {sorted(unused)}"


ROBOT_SIDE = ["haptic_common", "haptic_description", "haptic_glance_controller",
              "haptic_dataset", "ham_learning", "ham_agent", "haptic_drivers"]


@pytest.mark.parametrize("package", ROBOT_SIDE)
def test_robot_side_packages_do_not_depend_on_the_simulator(package: str) -> None:
    deps, _ = declared(package)
    assert not (imports_of(package) | deps) & NOT_ON_ROBOT


def test_robot_side_modules_import_with_the_simulator_unimportable() -> None:
    """Every module of the robot-side packages imports in a process where `haptic_sim` (and,
    for haptic_common, `mujoco` too) cannot be imported."""
    modules = []
    for package in ROBOT_SIDE:
        for path in sorted((SRC / package / package).glob("*.py")):
            modules.append(f"{package}.{path.stem}" if path.stem != "__init__" else package)
    script = textwrap.dedent(f"""
        import importlib, importlib.abc, sys

        class Block(importlib.abc.MetaPathFinder):
            def __init__(self, names):
                self.names = names
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in self.names:
                    raise ImportError(f"{{name}} is blocked (not on the robot computer)")
                return None

        sys.meta_path.insert(0, Block({{"haptic_sim", "mujoco"}}))
        import haptic_common.messages, haptic_common.zones, haptic_common.validation
        import haptic_common.spinning, haptic_common.paths
        sys.meta_path[0] = Block({{"haptic_sim"}})
        for name in {modules!r}:
            importlib.import_module(name)
        print("imported", len({modules!r}))
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"imported {len(modules)}" in out.stdout


def test_benchmarks_import_no_test_module() -> None:
    """A benchmark measures the installed stack: what it needs of the test harness lives in a
    package (haptic_bringup.graph_harness), never on a path into tests/."""
    tests = {p.stem for p in (SRC.parents[1] / "tests").rglob("*.py")}
    for bench in sorted((SRC.parents[1] / "benchmarks").glob("*.py")):
        tree = ast.parse(bench.read_text())
        imported = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
                    for a in n.names}
        imported |= {n.module.split(".")[0] for n in ast.walk(tree)
                     if isinstance(n, ast.ImportFrom) and n.module and not n.level}
        assert not imported & tests, f"{bench.name} imports test modules {imported & tests}"
        assert '"tests"' not in bench.read_text(), f"{bench.name} puts tests/ on its path"


# Modules that are no node (*_node.py) and no command line (*_cli.py) but talk to a graph.
ROS_MODULES = {
    "haptic_common": {"qos", "spinning", "operator", "glance_client", "cli"},  # node helpers
    "haptic_sim": {"sim_backend"},  # the sim node's backend publishes the sim clock
    "haptic_bringup": {"conformance_checks", "graph_harness", "graph_monitor", "robot_stack",
                       "wait_for_driver"},  # launch-time tools that watch a running graph
    "ham_agent": {"live",  # the live environment: glances through the running graph
                  "online_eval_client"},  # the online protocol's client program
}
ROS_FREE = ["haptic_description", "haptic_dataset", "ham_learning"]


@pytest.mark.parametrize("package", PY_PACKAGES)
def test_rclpy_only_in_nodes_clis_and_the_listed_ros_modules(package: str) -> None:
    """The cores run without ROS: rclpy is imported by node and CLI modules, and by the few
    modules ROS_MODULES lists, nowhere else (and never in a ROS-free package)."""
    allowed = ROS_MODULES.get(package, set())
    for path in sorted((SRC / package / package).rglob("*.py")):
        tree = ast.parse(path.read_text())
        uses = any((isinstance(n, ast.Import) and any(a.name.split(".")[0] == "rclpy"
                                                       for a in n.names))
                   or (isinstance(n, ast.ImportFrom) and n.level == 0 and n.module
                       and n.module.split(".")[0] == "rclpy") for n in ast.walk(tree))
        if not uses:
            continue
        where = path.relative_to(SRC)
        assert package not in ROS_FREE, f"{where}: {package} runs without ROS"
        assert (path.stem.endswith(("_node", "_cli")) or path.stem in allowed), (
            f"{where} imports rclpy: move the ROS part into a node or CLI module")


def test_the_ros_free_packages_declare_no_ros_dependency() -> None:
    for package in ROS_FREE:
        deps, _ = declared(package)
        assert not deps & (ROS - {"ament_index_python"}), f"{package}: {sorted(deps & ROS)}"


@pytest.mark.parametrize("package", PY_PACKAGES)
def test_executables_install_where_ros_finds_them(package: str) -> None:
    """`lib/<package>/` (what `ros2 run` and haptic_launch look in), set by setup.cfg."""
    text = (SRC / package / "setup.cfg").read_text()
    assert f"script_dir=$base/lib/{package}" in text
    assert f"install_scripts=$base/lib/{package}" in text
