"""One online identification without ROS (ham_learning.identify): the shipped 3-glance model
against the shipped dataset's glances, as the agent runs it against the robot."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from ham_learning.checkpoint import load_checkpoint
from ham_learning.identify import identify
from ham_learning.paths import default_models_dir, model_name
from haptic_common.zones import PHI_LIMIT
from haptic_dataset.dataset import load_dataset
from haptic_dataset.lookup import GlanceTable
from haptic_dataset.paths import default_dataset_path


@pytest.fixture(scope="module")
def setup():
    ds = load_dataset(default_dataset_path())
    model, meta = load_checkpoint(default_models_dir() / model_name(3, False))
    return GlanceTable(ds), model, [str(o) for o in meta["objects"]]


def glances_on(table: GlanceTable, label: int, seen: list):
    def glance(x: float, phi: float) -> tuple[int, np.ndarray]:
        pose = torch.tensor([[x, phi / PHI_LIMIT]], dtype=torch.float32)
        seen.append((x, phi))
        return 0, table.lookup_raw(torch.tensor([label]), pose)[0].reshape(16, 16).numpy()
    return glance


def test_each_object_is_identified_and_each_glance_reported(setup) -> None:
    table, model, names = setup
    for label, name in enumerate(names):
        seen, steps = [], []
        ident = identify(model, names, glances_on(table, label, seen), 3,
                         on_glance=steps.append)
        assert ident.label == name and not ident.cancelled
        assert len(ident.x) == len(seen) == 3 and [s.done for s in steps] == [1, 2, 3]
        assert ident.x == [x for x, _ in seen] and ident.outcomes == [0, 0, 0]
        assert abs(max(ident.phi, key=abs)) <= PHI_LIMIT + 1e-9
        assert steps[-1].probabilities == pytest.approx(ident.probabilities)
        assert sum(ident.probabilities) == pytest.approx(1.0, abs=1e-5)
        assert "after 3 glances" in ident.summary(3, 0.0)


def test_stop_when_sure_ends_at_the_first_sure_glance(setup) -> None:
    table, model, names = setup
    seen: list = []
    ident = identify(model, names, glances_on(table, 0, seen), 3, sure=0.5)
    assert len(ident.x) < 3 and max(ident.probabilities) >= 0.5
    assert "of 3 (sure: p >= 0.5)" in ident.summary(3, 0.5)


def test_a_cancel_stops_before_the_next_glance(setup) -> None:
    table, model, names = setup
    seen: list = []
    ident = identify(model, names, glances_on(table, 1, seen), 3,
                     cancelled=lambda: len(seen) >= 1)
    assert ident.cancelled and len(seen) == 1
    assert ident.summary(3, 0.0).startswith("cancelled after 1 of 3 glances")
