"""Make the haptic_sim sources importable without building the ROS workspace."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from haptic_description.kinematics import Kinematics
    from haptic_sim.simulator import HapticSimulator
    from haptic_sim.world import WorldConfig

SRC = Path(__file__).resolve().parents[2] / "ros_ws" / "src"
for pkg in ("haptic_common", "haptic_description", "haptic_sim", "haptic_glance_controller"):
    if str(SRC / pkg) not in sys.path:
        sys.path.insert(0, str(SRC / pkg))


@pytest.fixture(scope="session")
def config() -> WorldConfig:
    from haptic_sim.world import WorldConfig

    return WorldConfig.load()


@pytest.fixture
def sim(config: WorldConfig) -> HapticSimulator:
    """A fresh simulator per test (compiling takes ~0.3 s)."""
    from haptic_sim.simulator import HapticSimulator

    return HapticSimulator(config, seed=0)


@pytest.fixture(scope="session")
def shared_sim(config: WorldConfig) -> HapticSimulator:
    """One simulator for read-mostly tests; reset it before use."""
    from haptic_sim.simulator import HapticSimulator

    return HapticSimulator(config, seed=0)


@pytest.fixture(scope="session")
def kin(shared_sim: HapticSimulator) -> Kinematics:
    from haptic_description.kinematics import Kinematics

    return Kinematics(shared_sim.model)
