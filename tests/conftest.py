"""Shared fixtures: `ros_graph` runs real nodes in their own ROS_DOMAIN_ID and cleans up."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from haptic_bringup.cluster import LOOPBACK_ENV
from haptic_bringup.graph_harness import RosGraph

# Ray reads it when it is imported, in every process: before any test imports Ray, so every
# cluster a test starts (and every process it starts) keeps its sockets on 127.0.0.1
os.environ.update(LOOPBACK_ENV)

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def ros_graph(tmp_path: Path) -> Iterator[RosGraph]:
    """A fresh graph per test; every process it started is stopped even if the test fails."""
    graph = RosGraph(tmp_path / "logs")
    try:
        yield graph
    finally:
        graph.close()


@pytest.fixture(autouse=True)
def _ieee_subnormals() -> Iterator[None]:
    """ham_agent's Trainer flushes denormal floats process-wide (fast Adam steps); tests that
    run after one in the same process (hypothesis' float strategies) need them back."""
    yield
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_flush_denormal(False)
