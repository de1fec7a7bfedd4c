"""`haptic_launch GRAPH --driver sim|mock|external` swaps the graph's driver node; external
waits for a driver you run and fails naming the silent topic; graphs/robot.yaml runs the real
drivers, and `--emulate` points them at the emulators, on ports of their own per domain."""

from __future__ import annotations

import subprocess

import pytest
from haptic_bringup.graph_spec import GraphError, load_graph, select_driver, share_dir


def commands(*args: str) -> list[str]:
    out = subprocess.run(["haptic_launch", *args, "--print"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout.splitlines()


def test_the_driver_option_swaps_only_the_driver_node() -> None:
    sim, mock, ext = (commands("demo", "--driver", d) for d in ("sim", "mock", "external"))
    assert len(sim) == len(mock) == len(ext) == 7
    assert any("/sim_node " in c and "lockstep" not in c for c in sim)
    assert any("/mock_driver " in c for c in mock) and not any("sim_node" in c for c in mock)
    assert any("/wait_for_driver " in c for c in ext) and not any("sim_node" in c for c in ext)
    assert sim[1:] == mock[1:] == ext[1:]  # controllers, agent, CLI unchanged
    graph = select_driver(load_graph("demo"), "mock")
    assert graph.nodes[0].parameters == {"lockstep": True}  # the graph's choice is kept


def test_a_graph_without_a_driver_role_is_refused() -> None:
    with pytest.raises(GraphError, match="role: driver"):
        select_driver(load_graph("robot"), "mock")
    with pytest.raises(GraphError, match="driver must be one of"):
        select_driver(load_graph("demo"), "gazebo")


def test_the_external_robot_graph_has_adapters_controllers_and_agent_but_no_driver() -> None:
    names = [n.name for n in load_graph("robot_external").nodes]
    assert names == ["wait_for_driver", "myrmex_adapter", "ft_adapter",
                     "cartesian_impedance_controller", "glance_controller", "ham_agent"]
    for cmd in commands("robot_external"):
        assert "sim_node" not in cmd and "mock_driver" not in cmd


def test_the_robot_graph_runs_the_three_real_drivers() -> None:
    names = [n.name for n in load_graph("robot").nodes]
    assert names == ["fri_driver", "netft_driver", "myrmex_driver", "myrmex_adapter",
                     "ft_adapter", "cartesian_impedance_controller", "glance_controller",
                     "ham_agent"]
    for cmd in commands("robot"):
        assert "sim_node" not in cmd and "haptic_emulator" not in cmd
        assert "port:=" not in cmd  # the lab's addresses come from the drivers' YAML files


def test_emulate_starts_the_emulator_first_and_points_the_drivers_at_it(tmp_path) -> None:
    from haptic_bringup.emulation import START_TIMEOUT_S, endpoints, with_emulator

    graph = with_emulator(load_graph("robot"), 17)
    e = endpoints(17)
    assert graph.nodes[0].name == "haptic_emulator"
    assert graph.nodes[0].parameters == {
        "address": "127.0.0.1", "fri_remote_port": e["fri_port"],
        "netft_rdt_port": e["rdt_port"], "netft_http_port": e["http_port"],
        "myrmex_link": "/tmp/haptic_myrmex_17"}
    by_name = {n.name: n for n in graph.nodes}
    assert by_name["fri_driver"].parameters == {"address": "127.0.0.1", "port": 20170,
                                                "connect_timeout": START_TIMEOUT_S}
    assert by_name["netft_driver"].parameters == {"address": "127.0.0.1", "rdt_port": 20171,
                                                  "http_port": 20172,
                                                  "http_timeout": START_TIMEOUT_S}
    assert by_name["myrmex_driver"].parameters == {"device": "/tmp/haptic_myrmex_17"}
    assert [n.name for n in graph.nodes[1:]] == [n.name for n in load_graph("robot").nodes]
    assert endpoints(18)["fri_port"] != e["fri_port"]  # another domain, other ports
    with pytest.raises(GraphError, match="role: device"):
        with_emulator(load_graph("demo"), 0)
    printed = commands("robot", "--emulate", "--domain-id", "17")
    assert "/haptic_emulator " in printed[0] and len(printed) == 9


def test_external_waits_for_a_driver_run_elsewhere(ros_graph) -> None:
    ros_graph.start("haptic_sim", "haptic_sim", "sim_node",
                    params=[share_dir("haptic_sim") / "config/sim.yaml"],
                    parameters={"lockstep": True})
    out = subprocess.run(["haptic_launch", "glance", "--driver", "external", "--domain-id",
                          str(ros_graph.domain_id), "--duration", "8"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout[-3000:]
    assert "driver ready" in out.stdout and "wait_for_driver finished its job" in out.stdout


def test_without_a_driver_the_wait_names_the_silent_topics(ros_graph) -> None:
    proc = ros_graph.start("wait_for_driver", "haptic_bringup", "wait_for_driver",
                           parameters={"timeout": 2.0},
                           remappings={"joint_states": "/lwr/joint_states"})
    assert proc.wait(timeout=30) == 1
    log = ros_graph.log("wait_for_driver")
    assert "no data on '/lwr/joint_states'" in log and "no data on '/tactile/image'" in log
