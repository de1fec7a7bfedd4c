"""A two-node Ray cluster on this machine for the cluster tests, shared by the whole session
(it takes ~7 s to start): every connection on 127.0.0.1, stopped through its handle."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest


@dataclass
class LocalCluster:
    """`ray.cluster_utils.Cluster`: a head and one worker node, one CPU each (one robot
    stack each); `add_worker` / `remove` change it (the node-loss tests)."""

    cluster: Any

    @property
    def address(self) -> str:
        return self.cluster.address

    @property
    def session(self) -> str:
        """The session name every one of its processes' command lines carries."""
        return self.cluster.head_node.session_name

    def add_worker(self, cpus: int = 1, **node_args: Any) -> Any:
        """A node more (`env_vars`: its raylet's environment overrides)."""
        return self.cluster.add_node(num_cpus=cpus, **node_args)

    def remove(self, node: Any) -> None:
        self.cluster.remove_node(node, allow_graceful=False)

    def workers(self) -> list[Any]:
        return list(self.cluster.worker_nodes)


@pytest.fixture(scope="session")
def ray_cluster() -> Iterator[LocalCluster]:
    from ray.cluster_utils import Cluster

    # LOOPBACK_ENV is set by tests/conftest.py, before Ray is imported
    cluster = Cluster(initialize_head=True,
                      head_node_args={"num_cpus": 1, "include_dashboard": False})
    cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    try:
        yield LocalCluster(cluster)
    finally:
        import ray

        if ray.is_initialized():
            ray.shutdown()
        cluster.shutdown()
