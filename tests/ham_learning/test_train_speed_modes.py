"""The training rollout's gradient modes (full, last_glance) and matmul dtypes, on a synthetic
dataset: validated options, what last_glance detaches, the same model as `HAM.forward`,
batched evaluation equal to batch-by-batch, and a short fast-mode run that learns."""

from __future__ import annotations

import pytest
import torch
from ham_learning.model import HAM, HamConfig, ham_loss
from ham_learning.rollouts import evaluate_policy
from ham_learning.train_config import TrainConfig, load_config
from ham_learning.trainer import train
from haptic_dataset.dataset import load_dataset
from haptic_dataset.lookup import GlanceTable
from haptic_dataset.synthetic import make_synthetic


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return load_dataset(make_synthetic(tmp_path_factory.mktemp("ds") / "syn.h5"))


@pytest.fixture(scope="module")
def table(ds) -> GlanceTable:
    return GlanceTable(ds)


def test_gradient_and_matmul_options_are_validated() -> None:
    tc = TrainConfig.from_config(load_config())
    assert tc.gradient in ("full", "last_glance") and tc.matmul == "auto"
    for key, good in (("gradient", "full"), ("gradient", "last_glance"), ("matmul", "auto"),
                      ("matmul", "float32"), ("matmul", "bfloat16")):
        assert getattr(TrainConfig.from_config({"training": {key: good}}), key) == good
    for key, bad in (("gradient", "truncated"), ("gradient", "Full"), ("gradient", 1),
                     ("matmul", "float16"), ("matmul", "bf16"), ("matmul", "Auto")):
        with pytest.raises(ValueError, match=f"training.{key} must be"):
            TrainConfig.from_config({"training": {key: bad}})
    model = HAM(HamConfig())
    with pytest.raises(ValueError, match="gradient must be"):
        model.rollout(lambda lab, pose: torch.zeros(4, 256), torch.arange(4), 2,
                      gradient="last")


class _Recorder:
    """A sensor whose glances are leaves that require grad, to ask where gradients reach."""

    def __init__(self, table: GlanceTable) -> None:
        self.table, self.inputs = table, []

    def __call__(self, labels: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        p = self.table.lookup(labels, pose).clone().requires_grad_(True)
        self.inputs.append(p)
        return p


def _run(table: GlanceTable, gradient: str, glances: int = 4):
    torch.manual_seed(0)
    model = HAM(HamConfig())
    labels = torch.arange(4).repeat(4)
    rec = _Recorder(table)
    ep = model.rollout(rec, labels, glances, generator=torch.Generator().manual_seed(1),
                       gradient=gradient)
    return model, rec.inputs, ham_loss(ep, labels)


def test_last_glance_detaches_the_earlier_glances(table) -> None:
    grads = {}
    for mode in ("full", "last_glance"):
        _, inputs, losses = _run(table, mode)
        g = torch.autograd.grad(losses.nll, inputs, allow_unused=True,
                                materialize_grads=True)
        grads[mode] = [float(x.abs().sum()) for x in g]
    assert all(v > 0 for v in grads["full"])  # every glance's pressure shapes the answer
    assert grads["last_glance"][:-1] == [0.0, 0.0, 0.0]  # earlier glances: inputs only
    assert grads["last_glance"][-1] > 0


def test_both_modes_share_the_forward_and_the_policy_gradients(table) -> None:
    """Same seed: the same episode and losses; REINFORCE, baseline and classifier-head
    gradients (they read detached states) are equal; only the core's gradient differs."""
    grads = {}
    for mode in ("full", "last_glance"):
        model, _, losses = _run(table, mode)
        model.zero_grad(set_to_none=True)
        losses.total.backward()
        grads[mode] = ({k: v.grad.clone() for k, v in model.named_parameters()},
                       losses.total.item())
    (full, lf), (last, ll) = grads["full"], grads["last_glance"]
    assert lf == ll
    for name in ("location.mean.weight", "baseline.weight", "classifier.weight"):
        torch.testing.assert_close(full[name], last[name], rtol=0, atol=0)
        assert full[name].abs().sum() > 0
    assert not torch.allclose(full["core.weight_hh"], last["core.weight_hh"])
    assert not torch.allclose(full["glimpse.fc_p.weight"], last["glimpse.fc_p.weight"])


@pytest.mark.parametrize("cfg", [HamConfig(), HamConfig(std=None),
                                 HamConfig(std=0.6, out_of_range="resample")])
@pytest.mark.parametrize("random_policy", [False, True])
def test_rollout_is_the_forward_episode(table, cfg: HamConfig, random_policy: bool) -> None:
    torch.manual_seed(2)
    model = HAM(cfg)
    labels = torch.arange(4).repeat(4)
    a = model(lambda lab, pose: table(lab, pose[:, 0], pose[:, 1]), labels, 5,
              random_policy=random_policy, generator=torch.Generator().manual_seed(3))
    b = model.rollout(table.lookup, labels, 5, random_policy=random_policy,
                      generator=torch.Generator().manual_seed(3))
    for x, y in ((a.poses, b.poses), (a.log_probs, b.log_probs), (a.log_pi, b.log_pi),
                 (a.baselines, b.baselines)):
        torch.testing.assert_close(x, y, atol=1e-5, rtol=1e-5)
    c = model.rollout(table.lookup, labels, 5, random_policy=random_policy,
                      generator=torch.Generator().manual_seed(3), matmul="bfloat16")
    torch.testing.assert_close(c.log_probs, a.log_probs, atol=0.05, rtol=0)


def test_vectorised_lookup_is_the_nearest_lookup(table) -> None:
    gen = torch.Generator().manual_seed(0)
    pose = torch.rand(5000, 2, generator=gen) * 2.4 - 1.2
    half = torch.randint(-20, 21, (5000, 2), generator=gen).float() * (table.dx / 2)
    labels = torch.randint(0, table.classes, (5000,), generator=gen)
    for p in (pose, half):
        assert torch.equal(table.lookup(labels, p), table(labels, p[:, 0], p[:, 1]))


@pytest.mark.parametrize("random_policy", [False, True])
def test_batched_evaluation_is_batch_by_batch(table, random_policy: bool) -> None:
    torch.manual_seed(4)
    model = HAM(HamConfig())
    got = evaluate_policy(model, table, 3, random_policy, batch_size=16, batches=5, seed=9)
    gen = torch.Generator().manual_seed(9)
    labels = torch.arange(4).repeat_interleave(4)
    correct = torch.zeros(3)
    with torch.no_grad():
        for _ in range(5):
            ep = model(lambda lab, pose: table(lab, pose[:, 0], pose[:, 1]), labels, 3,
                       random_policy=random_policy, generator=gen, every_glance=True)
            correct += (ep.log_probs_by_glance.argmax(-1) == labels[:, None]).float().sum(0)
    assert got["accuracy_by_glance"] == (correct / 80).tolist()


def test_a_short_fast_mode_run_learns_alike_in_both_dtypes(ds) -> None:
    """The same seed in float32 and bfloat16 matmuls: both learn, to accuracies within the
    evaluation's noise of each other (the dtype is arithmetic, not a different model)."""
    acc = {}
    for dtype in ("float32", "bfloat16"):
        tc = TrainConfig(glances=3, steps=150, eval_every=75, eval_batches=10, seed=1,
                         gradient="last_glance", matmul=dtype)
        m = train(ds, HamConfig(), tc, None, progress=False)
        assert m["final"]["accuracy"] > 0.6, (dtype, m["final"])  # chance is 0.25
        assert m["final"]["matmul"] == "float32" and m["training"]["gradient"] == "last_glance"
        assert m["curve"][0]["matmul"] == dtype  # the learning curve in the training's dtype
        assert m["arithmetic"]["setting"] == m["arithmetic"]["dtype"] == dtype
        acc[dtype] = m["final"]["accuracy"]
    # 640 evaluation episodes: a binomial sd of <= 2 points; 0.1 is ~5 sd
    assert abs(acc["float32"] - acc["bfloat16"]) <= 0.1, acc
