"""Training through the simulator's tactile defects and for objects placed a little
off (ham_learning.augment)."""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import torch
from ham_learning import augment
from ham_learning.augment import TactileAugment, yaw_images
from ham_learning.model import HamConfig
from ham_learning.resume import ARITHMETIC_FIELDS, AUGMENT_FIELDS, fingerprint
from ham_learning.train_cli import main
from ham_learning.train_config import TrainConfig
from ham_learning.trainer import Trainer
from haptic_dataset.dataset import load_dataset
from haptic_dataset.lookup import PHI_SCALE, GlanceTable, normalise_pressure
from haptic_dataset.synthetic import make_synthetic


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
    # (the matmul dtype is arithmetic, never an input: ham_learning.arithmetic)
    assert set(fp_clean["training"]) == (set(asdict(TrainConfig())) - set(AUGMENT_FIELDS)
                                         - set(ARITHMETIC_FIELDS))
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


def _line(col: int, value: float = 0.3) -> torch.Tensor:
    """A contact line along the pad's y axis (rows), as an extruded object's ridge gives."""
    img = torch.zeros(1, 16, 16)
    img[0, :, col] = value
    return img.reshape(1, 256)


def test_a_turned_object_shortens_a_tilted_glances_line_but_only_turns_a_level_one() -> None:
    line, zero = _line(5), torch.zeros(1)
    assert torch.allclose(yaw_images(line, torch.tensor([0.4]), zero), line, atol=1e-6)
    yaw = torch.tensor([math.radians(5.0)])
    level = yaw_images(line, zero, yaw).reshape(16, 16)
    assert (level > 0.05).sum(dim=1).bool().all()  # still touches along all 16 rows
    ends = [float(level[r].argmax()) for r in (0, 15)]
    assert ends[0] != ends[1]  # ... turned: its ends in different columns
    assert abs(float(level.max()) - 0.3) < 0.05
    for phi, end in ((0.13 * math.pi, 15), (-0.13 * math.pi, 0)):  # as the sim turns them
        tilted = yaw_images(line, torch.tensor([phi]), yaw).reshape(16, 16)
        rows = torch.nonzero(tilted.amax(dim=1) > 0).flatten().tolist()
        # 3.1 mm gap over the pad at 0.13 pi: a stub of a few rows at one end, pressed on
        # until its deepest taxel reads as deep as the line did (the tactile event)
        assert 1 <= len(rows) <= 5 and end in rows, rows
        assert abs(float(tilted.max()) - 0.3) < 0.05
        flipped = yaw_images(line, torch.tensor([phi]), -yaw).reshape(16, 16)
        assert 15 - end in torch.nonzero(flipped.amax(dim=1) > 0).flatten().tolist()
    blank = torch.zeros(2, 256)  # failed glances stay blank
    assert torch.equal(yaw_images(blank, torch.zeros(2), torch.full((2,), 0.1)), blank)


def test_the_yaw_model_gives_the_simulators_own_turned_glances(plain_arm) -> None:
    """The model's image against the simulator's, glance by glance, on turned objects."""
    tac = plain_arm.sim.config.tactile  # the model's sensor constants are the simulated one's
    assert (tac["rows"], tac["cols"]) == (augment.ROWS, augment.COLS)
    assert (tac["pitch"], tac["full_scale_depth"]) == (augment.PITCH, augment.FULL_SCALE_DEPTH)

    def glance(obj: str, x: float, phi: float, yaw_deg: float) -> torch.Tensor | None:
        plain_arm.place(obj, "zone_2", dyaw=math.radians(yaw_deg))
        img = plain_arm.glance("zone_2", x, phi)
        return None if img is None else torch.from_numpy(img.reshape(1, 256).astype(np.float32))

    def cos(a: torch.Tensor, b: torch.Tensor) -> float:
        a, b = normalise_pressure(a), normalise_pressure(b)
        return float((a * b).sum() / (a.norm() * b.norm()))

    model, unturned = [], []
    for obj, x, phin in (("prism", 0.22, 0.44), ("house", 0.22, 0.44), ("cuboid", -0.5, -0.6),
                         ("half_cylinder", 0.3, 0.8), ("house", -0.4, 0.0)):
        base = glance(obj, x, phin * PHI_SCALE, 0.0)
        assert base is not None, (obj, x, phin)
        for yaw in (-5.0, 5.0):
            turned = glance(obj, x, phin * PHI_SCALE, yaw)
            assert turned is not None, (obj, x, phin, yaw)
            made = yaw_images(base, torch.tensor([phin * PHI_SCALE]),
                              torch.tensor([math.radians(yaw)]))
            model.append(cos(made, turned))
            unturned.append(cos(base, turned))
    # measured: 0.91 0.83 0.95 0.96 0.63 0.66 0.93 0.93 0.57 0.48 (the last two: the level
    # pad at the house's ridge, the turned line half off the pad; unturned 0.70 0.58)
    assert float(np.median(model)) > 0.75 and sum(c > 0.6 for c in model) >= 7, model
    assert float(np.median(model)) > float(np.median(unturned)) + 0.2, (model, unturned)


def test_the_trainer_turns_each_episodes_object_once(tmp_path: Path) -> None:
    table = GlanceTable(load_dataset(make_synthetic(tmp_path / "syn.h5")))
    tr = Trainer(table, HamConfig(), TrainConfig(glances=2, batch_size=64, jitter_yaw_deg=5.0))
    tr.step()
    yaw = tr._yaw
    assert yaw is not None and yaw.shape == (64,) and yaw.abs().max() <= math.radians(5.0)
    assert yaw.std() > math.radians(1.0)  # per episode
    labels = torch.arange(4).repeat(16)
    pose = torch.stack((torch.full((64,), 0.1), torch.full((64,), 0.5)), dim=1)
    want = normalise_pressure(yaw_images(table.lookup_raw(labels, pose),
                                         pose[:, 1] * PHI_SCALE, yaw))
    assert torch.equal(tr.sensor(labels, pose), want)
    assert not torch.equal(want, table.lookup(labels, pose))
    for bad in (-1.0, 31.0, float("nan")):
        with pytest.raises(ValueError, match="jitter_yaw_deg"):
            TrainConfig(jitter_yaw_deg=bad)
    assert fingerprint("d", HamConfig(), tr.tc)["training"]["jitter_yaw_deg"] == 5.0
    assert "jitter_yaw_deg" not in fingerprint("d", HamConfig(), TrainConfig())["training"]
    with pytest.raises(ValueError, match="episode source"):
        Trainer(table, HamConfig(), TrainConfig(jitter_yaw_deg=5.0), source=object())
