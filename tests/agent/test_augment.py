"""Issue 12 item 5: training with the simulator's tactile defects (ham_agent.augment)."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import torch
from ham_agent.augment import TactileAugment
from ham_agent.dataset import load_dataset
from ham_agent.lookup import GlanceTable
from ham_agent.model import HamConfig
from ham_agent.synthetic import make_synthetic
from ham_agent.train import AUGMENT_FIELDS, TrainConfig, Trainer, fingerprint, main


def test_each_defect_does_what_the_simulator_does_and_failed_glances_stay_blank() -> None:
    raw = torch.full((6, 256), 0.5)
    raw[0] = 0.0  # a failed glance: the agent sends zeros
    gen = torch.Generator().manual_seed(0)
    dead = TactileAugment(dead_taxels=7)(raw, gen)
    assert torch.equal(dead[0], raw[0])
    assert ((dead[1:] == 0).sum(dim=1) == 7).all() and ((dead[1:] == 0.5).sum(dim=1) == 249).all()
    assert len({tuple(np.flatnonzero(r.numpy() == 0)) for r in dead[1:]}) > 1  # per glance
    gain = TactileAugment(gain_std=0.1)(raw, gen)
    assert torch.equal(gain[0], raw[0]) and 0.03 < float(gain[1:].std() / 0.5) < 0.2
    noisy = TactileAugment(tactile_std=0.6)(raw, gen)
    assert torch.equal(noisy[0], raw[0]) and noisy.min() >= 0 and noisy.max() <= 1
    assert (noisy[1:] == 0).any() and (noisy[1:] == 1).any()  # clipped like the sim's image
    a = TactileAugment(0.02, 4, 0.1)
    assert torch.equal(a(raw, torch.Generator().manual_seed(3)),
                       a(raw, torch.Generator().manual_seed(3)))
    assert not TactileAugment().on and a.on


@pytest.mark.parametrize(("kw", "why"), [
    ({"tactile_std": -0.1}, "noise_tactile_std"), ({"dead_taxels": 2.5}, "noise_dead_taxels"),
    ({"dead_taxels": 300}, "<= 256"), ({"gain_std": 0.8}, "<= 0.5"),
    ({"gain_std": float("nan")}, "noise_gain_std"),
])
def test_bad_noise_settings_are_refused(kw, why) -> None:
    with pytest.raises(ValueError, match=why):
        TactileAugment(**kw)
    with pytest.raises(ValueError, match=why):
        TrainConfig(**{f"noise_{k}": v for k, v in kw.items()})


def test_the_trainer_reads_augmented_glances_and_the_fingerprint_knows(tmp_path: Path) -> None:
    ds = load_dataset(make_synthetic(tmp_path / "syn.h5"))
    table = GlanceTable(ds)
    labels = torch.arange(4).repeat(16)
    pose = torch.rand(64, 2) * 2 - 1
    clean = Trainer(table, HamConfig(), TrainConfig(glances=2))
    noisy = Trainer(table, HamConfig(), TrainConfig(glances=2, noise_tactile_std=0.05,
                                                    noise_dead_taxels=8))
    a, b = clean.sensor(labels, pose), noisy.sensor(labels, pose)
    assert torch.equal(a, table.lookup(labels, pose))
    touched = a.sum(dim=1) > 0
    assert touched.any() and not torch.allclose(a[touched], b[touched])
    assert torch.allclose(b[touched].sum(dim=1), torch.ones(int(touched.sum())))  # L1
    assert torch.equal(b[~touched], a[~touched])
    # off (the default) leaves the fields out: models trained before them still match
    fp_clean = fingerprint("d", HamConfig(), TrainConfig(glances=2))
    assert not any(k.startswith("noise_") for k in fp_clean["training"])
    assert set(fp_clean["training"]) == set(asdict(TrainConfig())) - set(AUGMENT_FIELDS)
    fp = fingerprint("d", HamConfig(), noisy.tc)["training"]
    assert fp["noise_tactile_std"] == 0.05 and fp["noise_dead_taxels"] == 8


def test_ham_train_refuses_a_malformed_noise_option(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--glances", "1", "--noise", "0.1,2"])
    assert exc.value.code == 2 and "--noise must be" in capsys.readouterr().err


def test_placement_jitter_shifts_each_episode_once(tmp_path: Path) -> None:
    ds = load_dataset(make_synthetic(tmp_path / "syn.h5"))
    table = GlanceTable(ds)
    tr = Trainer(table, HamConfig(), TrainConfig(glances=2, batch_size=64, jitter_x=0.3))
    tr.step()  # draws the batch's offsets
    shift = tr._shift
    assert shift is not None and shift.shape == (64,) and shift.abs().max() <= 0.3
    assert shift.std() > 0.05  # per episode, not one for the batch
    labels = torch.arange(4).repeat(16)
    for x in (-0.2, 0.4):  # two glances of the same episodes: the same offsets
        pose = torch.stack((torch.full((64,), x), torch.zeros(64)), dim=1)
        want = table.lookup(labels, torch.stack((pose[:, 0] + shift, pose[:, 1]), dim=1))
        assert torch.equal(tr.sensor(labels, pose), want)
    for bad in (-0.1, 0.6, float("inf")):
        with pytest.raises(ValueError, match="jitter_x"):
            TrainConfig(jitter_x=bad)
    assert "jitter_x" not in fingerprint("d", HamConfig(), TrainConfig())["training"]
    with pytest.raises(ValueError, match="episode source"):  # an env serves its own glances
        Trainer(table, HamConfig(), TrainConfig(jitter_x=0.1), source=object())
