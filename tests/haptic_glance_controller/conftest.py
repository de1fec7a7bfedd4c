"""Make haptic_sim and haptic_glance_controller importable without building the ROS workspace,
and run glances in a plain loop: HapticSimulator + CartesianImpedanceController + GlanceMachine."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

SRC = Path(__file__).resolve().parents[2] / "ros_ws" / "src"
for pkg in ("haptic_common", "haptic_description", "haptic_sim", "haptic_glance_controller"):
    if str(SRC / pkg) not in sys.path:
        sys.path.insert(0, str(SRC / pkg))

if TYPE_CHECKING:
    from haptic_description.kinematics import Kinematics
    from haptic_sim.simulator import HapticSimulator
    from haptic_sim.world import WorldConfig




@pytest.fixture(scope="session")
def config() -> WorldConfig:
    from haptic_sim.world import WorldConfig

    return WorldConfig.load()


@pytest.fixture(scope="session")
def kin() -> Kinematics:
    from haptic_description.kinematics import Kinematics

    return Kinematics.from_description()


@pytest.fixture
def sim(config: WorldConfig) -> HapticSimulator:
    from haptic_sim.simulator import HapticSimulator

    return HapticSimulator(config, seed=0)
