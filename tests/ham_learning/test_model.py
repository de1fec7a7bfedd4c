"""HAM model, lookup, training loop and checkpoints on a synthetic dataset (no ROS)."""

from __future__ import annotations

import math
import pickle
from pathlib import Path

import pytest
import torch
from ham_learning.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from ham_learning.model import HAM, HamConfig, ham_loss
from ham_learning.train_config import TrainConfig, load_config
from ham_learning.trainer import Trainer, train
from haptic_dataset.dataset import load_dataset
from haptic_dataset.lookup import PHI_SCALE, GlanceTable
from haptic_dataset.synthetic import make_synthetic


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return load_dataset(make_synthetic(tmp_path_factory.mktemp("ds") / "syn.h5"))


@pytest.fixture(scope="module")
def table(ds) -> GlanceTable:
    return GlanceTable(ds)


def sensor_of(table: GlanceTable):
    return lambda labels, pose: table(labels, pose[:, 0], pose[:, 1])


def test_episode_shapes(table: GlanceTable) -> None:
    torch.manual_seed(0)
    model = HAM(HamConfig())
    labels = torch.tensor([0, 1, 2, 3, 0, 1])
    ep = model(sensor_of(table), labels, 3, generator=torch.Generator().manual_seed(0),
               every_glance=True)
    assert ep.log_probs.shape == (6, 4) and ep.log_probs_by_glance.shape == (6, 3, 4)
    assert ep.log_pi.shape == ep.baselines.shape == (6, 3) and ep.poses.shape == (6, 3, 2)
    assert torch.allclose(ep.log_probs.exp().sum(-1), torch.ones(6))
    assert ep.poses.abs().max() <= 1.0
    torch.testing.assert_close(ep.log_probs, ep.log_probs_by_glance[:, -1])
    # the first pose comes from the policy: with a zero core state it is tanh(bias) + noise
    greedy = model(sensor_of(table), labels, 2, greedy=True)
    first = torch.tanh(model.location.mean.bias).detach()
    torch.testing.assert_close(greedy.poses[:, 0], first.expand(6, 2))


def _grads(model: HAM, loss: torch.Tensor) -> dict[str, float]:
    model.zero_grad(set_to_none=True)
    loss.backward(retain_graph=True)
    return {n: (0.0 if p.grad is None else float(p.grad.abs().sum()))
            for n, p in model.named_parameters()}


def test_reinforce_reaches_the_location_net_and_nll_the_classifier_only(table) -> None:
    torch.manual_seed(1)
    model = HAM(HamConfig())
    labels = torch.arange(4).repeat(8)
    ep = model(sensor_of(table), labels, 4, generator=torch.Generator().manual_seed(1))
    losses = ham_loss(ep, labels)
    nll = _grads(model, losses.nll)
    assert nll["classifier.weight"] > 0 and nll["core.weight_ih"] > 0
    # the sampled pose is detached: no classification gradient leaks into the location net
    assert nll["location.mean.weight"] == 0 and nll["location.mean.bias"] == 0
    rf = _grads(model, losses.reinforce)
    assert rf["location.mean.weight"] > 0 and rf["location.mean.bias"] > 0
    assert rf["classifier.weight"] == 0 and rf["baseline.weight"] == 0  # advantage detached
    mse = _grads(model, losses.baseline)
    assert mse["baseline.weight"] > 0 and mse["location.mean.weight"] == 0


def test_random_policy_trains_the_classifier_only(table) -> None:
    model = HAM(HamConfig())
    labels = torch.arange(4).repeat(4)
    ep = model(sensor_of(table), labels, 3, random_policy=True,
               generator=torch.Generator().manual_seed(2))
    losses = ham_loss(ep, labels, random_policy=True)
    g = _grads(model, losses.total)
    assert g["classifier.weight"] > 0 and g["location.mean.weight"] == 0
    assert losses.total.item() == pytest.approx(losses.nll.item())


@pytest.mark.parametrize("mode", ["clip", "resample"])
def test_sampled_poses_stay_in_range(mode: str) -> None:
    model = HAM(HamConfig(std=0.8, out_of_range=mode))
    mean = torch.full((2000, 2), 0.9)
    pose, log_pi = model.sample_pose(mean, torch.full_like(mean, 0.8),
                                     torch.Generator().manual_seed(0))
    assert pose.abs().max() <= 1.0 and torch.isfinite(log_pi).all()
    at_edge = (pose == 1.0).float().mean()
    assert (at_edge > 0.3) if mode == "clip" else (at_edge < 0.01)


def test_nearest_lookup_is_exact_on_grid_points(ds, table: GlanceTable) -> None:
    o, nx, nphi = ds.outcome.shape
    oi, xi, pi = torch.meshgrid(torch.arange(o), torch.arange(nx), torch.arange(nphi),
                                indexing="ij")
    oi, xi, pi = oi.flatten(), xi.flatten(), pi.flatten()
    x = torch.tensor(ds.x, dtype=torch.float32)[xi]
    phi_n = torch.tensor(ds.phi / PHI_SCALE, dtype=torch.float32)[pi]
    got = table(oi, x, phi_n)
    raw = torch.from_numpy(ds.pressure).reshape(o, nx, nphi, 256)[oi, xi, pi]
    s = raw.sum(-1, keepdim=True)
    want = torch.where(s > 0, raw / s.clamp_min(1e-12), raw)
    torch.testing.assert_close(got, want)
    assert torch.allclose(got.sum(-1)[s[:, 0] > 0], torch.ones(1))
    # a pose off the grid by less than half a step gets the same entry
    jitter = 0.49 * table.dx
    torch.testing.assert_close(table(oi, (x + jitter).clamp(-1, 1), phi_n), got)
    # out-of-grid poses clamp onto the border
    ix, ip = table.indices(torch.tensor([-5.0, 5.0]), torch.tensor([-5.0, 5.0]))
    assert ix.tolist() == [0, nx - 1] and ip.tolist() == [0, nphi - 1]


def test_a_few_hundred_steps_beat_chance_clearly(ds) -> None:
    tc = TrainConfig(glances=2, steps=300, eval_every=300, eval_batches=10, seed=3)
    m = train(ds, HamConfig(), tc, None, progress=False)
    assert m["final"]["accuracy"] > 0.6, m["final"]  # chance is 0.25
    assert len(m["final"]["accuracy_by_glance"]) == 2


def test_training_is_seeded(ds) -> None:
    tc = TrainConfig(glances=2, steps=20, eval_every=20, eval_batches=2, seed=5)
    a = train(ds, HamConfig(), tc, None, progress=False)["model_obj"]
    b = train(ds, HamConfig(), tc, None, progress=False)["model_obj"]
    for (_, pa), (_, pb) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
        torch.testing.assert_close(pa, pb)


def test_checkpoint_round_trip(ds, table, tmp_path: Path) -> None:
    tc = TrainConfig(glances=3, steps=30, eval_every=30, eval_batches=2)
    out = tmp_path / "m.pt"
    m = train(ds, HamConfig(std=None), tc, out, progress=False)
    model, meta = load_checkpoint(out)
    assert meta["glances"] == 3 and meta["objects"] == list(ds.objects)
    assert meta["accuracy"] == m["final"]["accuracy"]
    assert model.config == HamConfig(std=None) and not model.training
    labels = torch.arange(4)
    a = model(sensor_of(table), labels, 3, greedy=True)
    b = m["model_obj"](sensor_of(table), labels, 3, greedy=True)
    # weights are stored as float16: the same model up to that rounding
    torch.testing.assert_close(a.log_probs, b.log_probs, atol=2e-2, rtol=0)
    for k, v in m["model_obj"].state_dict().items():
        torch.testing.assert_close(model.state_dict()[k], v, atol=2e-3, rtol=1e-3)
    assert out.with_suffix(".metrics.json").is_file()


class _Evil:
    def __reduce__(self):
        return (exec, ("raise SystemExit('code ran')",))


def test_a_corrupt_checkpoint_gets_a_clear_error(tmp_path: Path) -> None:
    good = save_checkpoint(tmp_path / "good.pt", HAM(HamConfig()), {"glances": 1})
    cases = {
        "truncated": good.read_bytes()[: good.stat().st_size // 2],
        "garbage": b"\x00not a checkpoint" * 10,
        "pickled code": pickle.dumps({"format": "ham-checkpoint", "x": _Evil()}),
    }
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(CheckpointError, match="not a loadable checkpoint"):
            load_checkpoint(tmp_path / name)
    blob = torch.load(good, weights_only=True)
    bad_shape = dict(blob, state_dict={**blob["state_dict"],
                                       "classifier.weight": torch.zeros(3, 256)})
    nan = dict(blob, state_dict={**blob["state_dict"],
                                 "baseline.bias": torch.tensor([math.nan])})
    for name, b, match in (("shape", bad_shape, "do not fit"), ("nan", nan, "non-finite"),
                           ("format", dict(blob, format="x"), "not a ham-checkpoint"),
                           ("version", dict(blob, version=9), "version")):
        torch.save(b, tmp_path / name)
        with pytest.raises(CheckpointError, match=match):
            load_checkpoint(tmp_path / name)
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path / "absent.pt")


def test_shipped_config_is_valid_and_bad_values_are_rejected() -> None:
    cfg = load_config()
    assert HamConfig.from_config(cfg).core_hidden == 256
    tc = TrainConfig.from_config(cfg)
    assert (tc.batch_size, tc.steps, tc.lr_decay, tc.lr_decay_steps) == (64, 10000, 0.97, 200)
    assert (tc.jitter_x, tc.jitter_yaw_deg) == (0.1, 5.0)  # the placement augmentation
    for bad in ({"optimizer": "lbfgs"}, {"lr": -1.0}, {"glances": 0}, {"nope": 1}):
        with pytest.raises(ValueError):
            TrainConfig.from_config({"training": bad})
    with pytest.raises(ValueError):
        HamConfig.from_config({"policy": {"out_of_range": "wrap"}})
    with pytest.raises(ValueError):
        HamConfig.from_config({"policy": {"std": 0.0}})


def test_per_model_keys_apply_to_that_model_only() -> None:
    cfg = load_config()
    assert cfg["per_model"] == {"ham_g08": {"seed": 1}}  # the shipped override (ham.yaml)
    assert TrainConfig.from_config(cfg, glances=8).seed == 1
    assert TrainConfig.from_config(cfg, glances=8, random_policy=True).seed == 0
    assert TrainConfig.from_config(cfg, glances=3).seed == 0
    assert TrainConfig.from_config(cfg, glances=8, seed=4).seed == 4  # the command line wins
    base = {"training": {"glances": 2}}
    assert TrainConfig.from_config({**base, "per_model": {"ham_g02": {"lr": 5e-4}}}).lr == 5e-4
    for bad, match in (({"ham_g11": {"seed": 1}}, "not a model name"),
                       ({"g08": {"seed": 1}}, "not a model name"),
                       ({"ham_g08": {"glances": 3}}, "fixed training keys"),
                       ({"ham_g08": {"nope": 1}}, "unknown or fixed"),
                       ({"ham_g08": 1}, "must map training keys"),
                       (["ham_g08"], "must map model names")):
        with pytest.raises(ValueError, match=match):
            TrainConfig.from_config({**base, "per_model": bad})


def test_learning_rate_schedule(table: GlanceTable) -> None:
    tr = Trainer(table, HamConfig(),
                 TrainConfig(lr=8e-4, lr_decay=0.97, lr_decay_steps=200, lr_min=1e-6))
    for step, want in ((0, 8e-4), (199, 8e-4), (200, 8e-4 * 0.97), (4999, 8e-4 * 0.97**24),
                       (10**6, 1e-6)):
        tr.step_count = step
        assert tr.lr() == pytest.approx(want)


def test_eval_table_and_plots_from_checkpoints(ds, tmp_path: Path, capsys) -> None:
    from ham_learning.evaluate import main_eval, main_plot
    from ham_learning.paths import model_name

    data = tmp_path / "syn.h5"
    make_synthetic(data)
    models = tmp_path / "models"
    for glances, rnd in ((1, False), (1, True), (10, False)):
        tc = TrainConfig(glances=glances, steps=40, eval_every=20, eval_batches=2,
                         random_policy=rnd)
        train(ds, HamConfig(), tc, models / model_name(glances, rnd), progress=False)
    assert main_eval(["--models", str(models), "--dataset", str(data), "--batches", "3",
                      "--json", str(tmp_path / "r.json")]) == 0
    out = capsys.readouterr().out
    assert "| 1 |" in out and "| 10 |" in out and "| 5 |" not in out
    assert main_plot(["--models", str(models), "--dataset", str(data),
                      "--out", str(tmp_path / "png")]) == 0
    for name in ("learning_curves.png", "glance_heatmap.png"):
        assert (tmp_path / "png" / name).read_bytes()[:4] == b"\x89PNG"
    (models / model_name(1, False)).write_bytes(b"broken")
    assert main_eval(["--models", str(models), "--dataset", str(data)]) == 2
    assert "not a loadable checkpoint" in capsys.readouterr().err


def test_stop_when_sure_answers_at_the_first_sure_glance() -> None:
    from ham_learning.rollouts import stop_when_sure

    p = torch.tensor([  # 3 episodes x 3 glances x 2 classes (probabilities)
        [[0.6, 0.4], [0.95, 0.05], [0.2, 0.8]],  # sure (and right) at glance 2, wrong later
        [[0.3, 0.7], [0.4, 0.6], [0.45, 0.55]],  # never sure: the last glance's answer
        [[0.01, 0.99], [0.9, 0.1], [0.9, 0.1]],  # sure (and wrong) at glance 1
    ])
    labels = torch.tensor([0, 1, 0])
    acc, used = stop_when_sure(p.log(), labels, 0.9)
    assert acc == pytest.approx(2 / 3) and used == pytest.approx((2 + 3 + 1) / 3)
    acc, used = stop_when_sure(p.log(), labels, 1.5)  # never early: the fixed-count answer
    assert acc == pytest.approx(2 / 3) and used == 3.0


def test_stop_when_sure_curves_and_the_chosen_rule(ds, tmp_path: Path, capsys) -> None:
    from ham_learning.evaluate import best_stop_rule, main_eval
    from ham_learning.paths import model_name

    data = tmp_path / "syn.h5"
    make_synthetic(data)
    models = tmp_path / "models"
    for glances, steps in ((1, 40), (3, 300)):
        tc = TrainConfig(glances=glances, steps=steps, eval_every=steps, eval_batches=2)
        train(ds, HamConfig(), tc, models / model_name(glances, False), progress=False)
    js = tmp_path / "sws.json"
    assert main_eval(["--models", str(models), "--dataset", str(data), "--batches", "4",
                      "--stop-when-sure", "--plot", str(tmp_path / "sws.png"),
                      "--json", str(js)]) == 0
    assert (tmp_path / "sws.png").read_bytes()[:4] == b"\x89PNG"
    import json

    rows = json.loads(js.read_text())["rows"]
    three = [r for r in rows if r["glances"] == 3]
    fixed = next(r for r in three if r["confidence"] >= 1.0)
    assert fixed["mean_glances"] == 3.0
    # a lower confidence stops sooner, never later
    used = [r["mean_glances"] for r in sorted(three, key=lambda r: r["confidence"])]
    assert used == sorted(used) and used[0] < 3.0
    assert "| 3 | fixed |" in capsys.readouterr().out
    # the chosen rule reaches the accuracy asked for, beating the fixed counts it undercuts
    best = best_stop_rule(rows, accuracy=0.0)
    assert best is not None and best["confidence"] < 1.0
    assert all(best["accuracy"] >= r["accuracy"] for r in rows
               if r["confidence"] >= 1.0 and r["mean_glances"] <= best["mean_glances"])
    with pytest.raises(SystemExit):  # argparse: exit 2 with the reason
        main_eval(["--plot", str(tmp_path / "x.png")])
