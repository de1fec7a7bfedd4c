"""The viz nodes' parameters: YAML restates the code defaults, bad values are refused."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

VIZ_CONFIG = Path(__file__).resolve().parents[2] / "ros_ws/src/haptic_viz/config"


def test_node_yamls_restate_the_code_defaults() -> None:
    from haptic_viz import robot_state_publisher_node as rsp
    from haptic_viz import tactile_viz_node as tv
    from haptic_viz.robot_state_publisher_node import RspParams
    from haptic_viz.tactile_viz_node import TactileVizParams

    for module, name in ((rsp, "robot_state_publisher"), (tv, "tactile_viz")):
        raw = yaml.safe_load((VIZ_CONFIG / f"{name}.yaml").read_text())
        assert raw[name]["ros__parameters"] == module.DEFAULTS
    assert RspParams.from_dict(rsp.DEFAULTS).zone_frame_prefix == "zone/"
    assert TactileVizParams.from_dict(tv.DEFAULTS).upscale == 8
    for bad, match in (({"zone_frame_prefix": "/zone"}, "frame prefix"),
                       ({"zones_file": "/nonexistent.yaml"}, "no such file"),
                       ({"typo": 1}, "unknown")):
        with pytest.raises(ValueError, match=match):
            RspParams.from_dict({**rsp.DEFAULTS, **bad})
    for bad, match in (({"upscale": 0}, "upscale"), ({"rows": 2.5}, "rows"),
                       ({"max_rate": -1.0}, "max_rate"), ({"cols": True}, "cols")):
        with pytest.raises(ValueError, match=match):
            TactileVizParams.from_dict({**tv.DEFAULTS, **bad})
