"""Every name is remappable: a driver publishing under its own names (as a real LWR4 / Myrmex /
F/T driver does) is wired in by remaps alone; without them the glance fails fast, naming the
topic it waits for."""

from __future__ import annotations

import time

from haptic_bringup.graph_spec import share_dir
from haptic_msgs.action import ExecuteGlance
from haptic_msgs.srv import PlaceObject

R = ExecuteGlance.Result
DRIVER = {  # the sim's names -> a real driver's names
    "joint_states": "/lwr/joint_states",
    "joint_impedance_command": "/lwr/joint_impedance_command",
    "ft_sensor/wrench": "/ft_sensor/netft/wrench",
    "tactile/image": "/myrmex/tactile_image",
}


def _share(pkg: str, rel: str) -> str:
    return str(share_dir(pkg) / rel)


def start_stack(g, controller_remaps: dict[str, str] | None) -> None:
    g.start("haptic_sim", "haptic_sim", "sim_node",
            params=[_share("haptic_sim", "config/sim.yaml")], parameters={"lockstep": True},
            remappings=DRIVER)
    g.start("cartesian_impedance_controller", "haptic_glance_controller",
            "cartesian_controller_node",
            params=[_share("haptic_glance_controller",
                           "config/cartesian_impedance_controller.yaml")],
            remappings=controller_remaps)
    g.start("glance_controller", "haptic_glance_controller", "glance_node",
            params=[_share("haptic_glance_controller", "config/glance_controller.yaml")],
            remappings=controller_remaps)


def test_a_glance_through_a_driver_with_its_own_topic_names(ros_graph) -> None:
    g = ros_graph
    start_stack(g, DRIVER)
    place = g.client(PlaceObject, "sim/place_object", timeout=30)
    assert g.call(place, PlaceObject.Request(object="cuboid", zone="zone_1")).success
    glance = g.action_client(ExecuteGlance, "execute_glance", timeout=30)
    res, _ = g.run_action(glance, ExecuteGlance.Goal(zone="zone_1", x=0.0, phi=0.0), timeout=60)
    assert res.outcome == R.SUCCESS, res.message
    names = dict(g.node.get_topic_names_and_types())
    assert "/myrmex/tactile_image" in names and "/tactile/image" not in names
    assert "/lwr/joint_states" in names and "/joint_states" not in names


def test_without_the_remaps_the_glance_names_the_silent_topic(ros_graph) -> None:
    g = ros_graph
    start_stack(g, None)
    glance = g.action_client(ExecuteGlance, "execute_glance", timeout=30)
    t0 = time.monotonic()
    res, _ = g.run_action(glance, ExecuteGlance.Goal(zone="zone_1", x=0.0, phi=0.0), timeout=30)
    assert time.monotonic() - t0 < 10.0
    assert res.outcome == R.ERROR and "no data on '/tactile/image'" in res.message, res.message
