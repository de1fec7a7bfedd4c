"""haptic_msgs builds as its definitions say: every constant the generated Python carries is the
value its .msg/.action/.srv file gives, the codes of each family are distinct, and the fields
the stack relies on have their standard types."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from haptic_msgs.action import ExecuteGlance
from haptic_msgs.msg import ContactEvent, ControllerState, GlanceState, JointImpedanceCommand
from haptic_msgs.srv import GetDriverInfo

MSGS = Path(__file__).resolve().parents[2] / "ros_ws" / "src" / "haptic_msgs"
CONSTANT = re.compile(r"^\s*(?:u?int\d+|byte|char)\s+([A-Z][A-Z0-9_]*)\s*=\s*(-?\d+)", re.M)


def file_constants(path: Path) -> dict[str, int]:
    """Constant name -> value, as written in an interface file."""
    return {k: int(v) for k, v in CONSTANT.findall(path.read_text())}


@pytest.mark.parametrize(("cls", "path"), [
    (ExecuteGlance.Result, "action/ExecuteGlance.action"),
    (ContactEvent, "msg/ContactEvent.msg"),
    (ControllerState, "msg/ControllerState.msg"),
    (GlanceState, "msg/GlanceState.msg"),
], ids=lambda v: getattr(v, "__name__", str(v)))
def test_generated_constants_are_the_files_and_distinct(cls, path: str) -> None:
    written = file_constants(MSGS / path)
    assert written, f"no constants found in {path}"
    assert {k: getattr(cls, k) for k in written} == written
    assert len(set(written.values())) == len(written), f"{path}: two codes share a value"


@pytest.mark.parametrize(("cls", "fields"), [
    (ExecuteGlance.Result, {"pressure": "sensor_msgs/Image",
                            "wrench": "geometry_msgs/WrenchStamped",
                            "sensor_pose": "geometry_msgs/PoseStamped"}),
    (JointImpedanceCommand, {"header": "std_msgs/Header", "name": "sequence<string>",
                             "position": "sequence<double>", "stiffness": "sequence<double>",
                             "damping": "sequence<double>"}),
    (GetDriverInfo.Response, {"status": "sequence<diagnostic_msgs/KeyValue>",
                              "joint_names": "sequence<string>"}),
], ids=lambda v: getattr(v, "__qualname__", "fields"))
def test_fields_have_their_standard_types(cls, fields: dict[str, str]) -> None:
    types = cls.get_fields_and_field_types()
    assert {k: types.get(k) for k in fields} == fields


def test_every_interface_file_is_generated() -> None:
    """Each .msg/.srv/.action file under haptic_msgs has its generated Python class."""
    import importlib

    kinds = {".msg": "msg", ".srv": "srv", ".action": "action"}
    files = sorted(p for p in MSGS.glob("*/*") if p.suffix in kinds)
    assert len(files) >= 10
    missing = [p.name for p in files
               if not hasattr(importlib.import_module(f"haptic_msgs.{kinds[p.suffix]}"), p.stem)]
    assert not missing, f"not generated: {missing}"
