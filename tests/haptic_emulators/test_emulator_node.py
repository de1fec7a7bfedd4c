"""The haptic_emulator node: its YAML, its operator side (place_object, diagnostics) and fault
parameters that are checked before anything changes."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from haptic_bringup.graph_spec import share_dir
from haptic_emulators.emulator_node import DEFAULTS, _point_link
from haptic_msgs.srv import PlaceObject
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters

CONFIG = share_dir("haptic_emulators") / "config/emulator.yaml"


def test_config_yaml_restates_the_defaults() -> None:
    params = yaml.safe_load(CONFIG.read_text())["haptic_emulator"]["ros__parameters"]
    assert params == DEFAULTS


def test_the_myrmex_link_never_replaces_a_real_file(tmp_path: Path) -> None:
    link = tmp_path / "myrmex"
    _point_link(link, "/dev/null")
    _point_link(link, "/dev/zero")  # a link is re-pointed atomically
    assert os.readlink(link) == "/dev/zero"
    real = tmp_path / "data"
    real.write_text("keep")
    with pytest.raises(ValueError, match="not a symlink"):
        _point_link(real, "/dev/null")
    assert real.read_text() == "keep"


def free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def double(v: float) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)


def test_operator_side_and_checked_faults(ros_graph, tmp_path: Path) -> None:
    g = ros_graph
    link = tmp_path / "myrmex"
    g.start("haptic_emulator", "haptic_emulators", "haptic_emulator", params=[CONFIG],
            parameters={"fri_remote_port": free_port(socket.SOCK_DGRAM),
                        "netft_rdt_port": free_port(socket.SOCK_DGRAM),
                        "netft_http_port": free_port(socket.SOCK_STREAM),
                        "myrmex_link": str(link)})
    diags: list[DiagnosticArray] = []
    g.node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
    g.spin_until(lambda: len(diags) >= 2, 30, "the emulator's diagnostics")
    names = {s.name for s in diags[-1].status}
    assert names == {f"haptic_emulator/{d}" for d in ("world", "krc", "netft", "myrmex")}
    world = {kv.key: kv.value for kv in diags[-1].status[0].values}
    assert int(world["physics_steps"]) > 500  # 1 kHz physics
    assert link.is_symlink() and os.readlink(link).startswith("/dev/pts/")

    place = g.client(PlaceObject, "/sim/place_object")
    assert g.call(place, PlaceObject.Request(object="house", zone="zone_1")).success
    bad = g.call(place, PlaceObject.Request(object="teapot", zone="zone_1"))
    assert not bad.success and "unknown object 'teapot'" in bad.message

    set_params = g.client(SetParameters, "/haptic_emulator/set_parameters")
    get_params = g.client(GetParameters, "/haptic_emulator/get_parameters")
    for name, value, reason in (("krc.loss", double(2.0), "[0, 1]"),
                                ("seed", ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                                                        integer_value=3), "fixed at start")):
        res = g.call(set_params, SetParameters.Request(parameters=[Parameter(name=name,
                                                                            value=value)]))
        assert not res.results[0].successful and reason in res.results[0].reason
    got = g.call(get_params, GetParameters.Request(names=["krc.loss", "seed"]))
    assert (got.values[0].double_value, got.values[1].integer_value) == (0.0, 0)  # unchanged

    res = g.call(set_params, SetParameters.Request(parameters=[
        Parameter(name="netft.loss", value=double(0.25))]))
    assert res.results[0].successful
    g.spin_until(lambda: any(kv.key == "fault_loss" or (kv.key == "faults" and "0.25" in kv.value)
                             for s in diags[-1].status if s.name.endswith("netft")
                             for kv in s.values), 5, "the fault in the box's status")
    code = g.stop("haptic_emulator")
    assert code == 0, g.log("haptic_emulator")[-3000:]
    assert not link.exists()  # the link goes with the emulator
