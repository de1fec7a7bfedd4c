"""One source of truth: every node YAML restates exactly the node's code defaults (no dead or
unknown keys), and the constants several packages need agree with their one owner."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import pytest
import yaml
from haptic_description.robot import default_robot

SRC = Path(__file__).resolve().parents[2] / "ros_ws" / "src"
CTRL = SRC / "haptic_glance_controller"
DRV = SRC / "haptic_drivers"
# (node module, its YAML, the node name in the YAML, the module holding its DEFAULTS dict)
NODES = [
    (CTRL / "haptic_glance_controller/cartesian_controller_node.py",
     CTRL / "config/cartesian_impedance_controller.yaml", "cartesian_impedance_controller",
     "haptic_glance_controller.impedance_control"),
    (CTRL / "haptic_glance_controller/glance_node.py", CTRL / "config/glance_controller.yaml",
     "glance_controller", "haptic_glance_controller.glance_machine"),
    (SRC / "haptic_sim/haptic_sim/sim_node.py", SRC / "haptic_sim/config/sim.yaml",
     "haptic_sim", "haptic_sim.sim_node"),
    (SRC / "ham_agent/ham_agent/agent_node.py", SRC / "ham_agent/config/ham_agent.yaml",
     "ham_agent", None),
    (DRV / "haptic_drivers/mock_driver_node.py", DRV / "config/mock_driver.yaml", "mock_driver",
     "haptic_drivers.mock_driver_node"),
    (DRV / "haptic_drivers/myrmex_adapter_node.py", DRV / "config/adapters.yaml",
     "myrmex_adapter", "haptic_drivers.myrmex_adapter"),
    (DRV / "haptic_drivers/ft_adapter_node.py", DRV / "config/adapters.yaml", "ft_adapter",
     "haptic_drivers.ft_adapter"),
]
# Keys of a DEFAULTS dict that are the robot's (robot.yaml) and so not restated in node YAMLs.
ROBOT_KEYS = {"stiffness", "damping", "max_stiffness", "max_damping", "move_stiffness"}


def literal_parameters(path: Path) -> dict[str, object]:
    """`declare_parameter("name", <literal>)` calls of a node module."""
    out = {}
    for node in ast.walk(ast.parse(path.read_text())):
        if (isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "declare_parameter"
                and len(node.args) == 2 and isinstance(node.args[0], ast.Constant)):
            try:
                out[node.args[0].value] = ast.literal_eval(node.args[1])
            except ValueError:
                pass
    return out


def same(a: object, b: object) -> bool:
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) \
            and not isinstance(a, bool) and not isinstance(b, bool):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15)
    return a == b


@pytest.mark.parametrize(("module", "yaml_path", "node", "defaults_module"), NODES,
                         ids=[n[2] for n in NODES])
def test_node_yaml_equals_the_code_defaults(module, yaml_path, node, defaults_module) -> None:
    import importlib

    code = literal_parameters(module)
    if defaults_module is not None:
        code.update(importlib.import_module(defaults_module).DEFAULTS)
    params = yaml.safe_load(yaml_path.read_text())[node]["ros__parameters"]
    unknown = set(params) - set(code)
    assert not unknown, f"{yaml_path.name}: keys no code declares: {sorted(unknown)}"
    for key, value in params.items():
        assert same(value, code[key]), f"{yaml_path.name}: {key} = {value}, code {code[key]}"
    missing = set(code) - set(params) - ROBOT_KEYS
    assert not missing, f"{yaml_path.name} does not restate {sorted(missing)}"


def test_robot_gains_have_one_source() -> None:
    from haptic_glance_controller.glance_machine import DEFAULTS as GLANCE
    from haptic_glance_controller.impedance_control import DEFAULTS as CONTROL
    from haptic_sim.world import WorldConfig

    imp = default_robot().impedance
    for key in ("stiffness", "damping", "max_stiffness", "max_damping"):
        assert CONTROL[key] == list(getattr(imp, key))
    assert GLANCE["move_stiffness"] == list(imp.stiffness)
    assert WorldConfig.load().impedance == imp.as_dict()  # the sim reads robot.yaml too


def test_rates_and_geometry_agree_with_their_owner() -> None:
    import mujoco
    from haptic_glance_controller.glance_machine import DEFAULTS as GLANCE
    from haptic_glance_controller.plain_loop import PERIOD

    robot = default_robot()
    sim = yaml.safe_load((SRC / "haptic_sim/config/sim.yaml").read_text())
    rate = sim["haptic_sim"]["ros__parameters"]["state_rate"]
    assert rate == pytest.approx(1.0 / robot.robot["cycle_time"]) and 1.0 / rate == PERIOD
    model = mujoco.MjModel.from_xml_path(str(robot.description_file()))
    housing = model.geom("myrmex_housing").size
    assert GLANCE["pad_half_extent"] == pytest.approx(float(max(housing[:2])))
    from haptic_drivers.mock_robot import MockParams

    assert MockParams().pad_half_extent == GLANCE["pad_half_extent"]


def test_the_pose_space_has_one_source() -> None:
    """+-0.3 pi: haptic_common.zones; the HAM's normalisation, the dataset grid and the glance
    machine read it from there (no restated literal in the code)."""
    from haptic_common.zones import PHI_LIMIT
    from haptic_dataset.dataset import DatasetSpec
    from haptic_dataset.lookup import PHI_SCALE

    assert PHI_SCALE == PHI_LIMIT == pytest.approx(0.3 * math.pi)
    spec = DatasetSpec.load()
    assert spec.phi[0] == pytest.approx(-PHI_LIMIT) and spec.phi[-1] == pytest.approx(PHI_LIMIT)
    for path in SRC.glob("*/*/*.py"):
        text = path.read_text()
        assert "3.14159" not in text and "0.9424777" not in text, path
        if path.name != "zones.py":
            assert "0.3 * math.pi" not in text and "0.3 * np.pi" not in text, path
