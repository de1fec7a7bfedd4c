"""The per-CPU matmul choice (ham_learning.arithmetic): `auto` is bfloat16 only on CPUs with
native bf16 matrix units, the choice reaches the trainer, the metrics and the agent's step,
and it is not part of a model's fingerprint (old checkpoints and resume files still match)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from ham_learning.arithmetic import (
    CpuArithmetic,
    cpu_arithmetic,
    inference_context,
    resolve_matmul,
)
from ham_learning.model import HAM, HamConfig
from ham_learning.paths import metrics_path
from ham_learning.resume import fingerprint
from ham_learning.train_config import TrainConfig
from ham_learning.trainer import Trainer, finished_metrics, train
from haptic_dataset.dataset import load_dataset
from haptic_dataset.lookup import GlanceTable
from haptic_dataset.synthetic import make_synthetic

AVX2 = CpuArithmetic("AVX2", amx_bf16=False, avx512_bf16=False)
ZEN4 = CpuArithmetic("AVX512", amx_bf16=False, avx512_bf16=True)
AMX = CpuArithmetic("AVX512", amx_bf16=True, avx512_bf16=True)


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return load_dataset(make_synthetic(tmp_path_factory.mktemp("ds") / "syn.h5"))


def test_auto_picks_bfloat16_only_with_native_bf16_matrix_units() -> None:
    assert resolve_matmul("auto", AVX2).dtype == "float32"
    assert resolve_matmul("auto", ZEN4).dtype == "float32"  # vector dot products only
    assert resolve_matmul("auto", AMX).dtype == "bfloat16"
    assert "no native bf16" in resolve_matmul("auto", AVX2).reason
    assert "AVX2" in resolve_matmul("auto", AVX2).reason
    for cpu in (AVX2, AMX):  # an explicit dtype is what the user asked for, on any CPU
        assert resolve_matmul("float32", cpu).dtype == "float32"
        assert resolve_matmul("bfloat16", cpu).dtype == "bfloat16"
    for bad in ("bf16", "float16", "", "AUTO"):
        with pytest.raises(ValueError, match="matmul must be one of"):
            resolve_matmul(bad, AVX2)


def test_this_cpu_is_read_from_torch() -> None:
    cpu = cpu_arithmetic()
    assert cpu.capability == torch.backends.cpu.get_cpu_capability()
    assert cpu.amx_bf16 == torch.cpu._is_amx_tile_supported()
    assert resolve_matmul("auto").dtype == ("bfloat16" if cpu.amx_bf16 else "float32")


def test_the_trainer_runs_the_resolved_dtype_and_the_metrics_say_so(ds) -> None:
    tc = TrainConfig(glances=2, steps=4, eval_every=2, eval_batches=1, batch_size=16)
    assert tc.matmul == "auto"
    want = resolve_matmul("auto")
    assert Trainer(GlanceTable(ds), HamConfig(), tc).matmul == want
    m = train(ds, HamConfig(), tc, None, progress=False)
    assert m["arithmetic"] == want.to_dict()
    assert m["curve"][0]["matmul"] == want.dtype and m["final"]["matmul"] == "float32"


def test_the_dtype_is_not_part_of_the_fingerprint(ds, tmp_path: Path) -> None:
    """A model trained with one dtype is the finished model of a run with any other (a
    cluster mixes CPUs), and files written when the fingerprint held the dtype still match."""
    fps = {mm: fingerprint("d", HamConfig(), TrainConfig(matmul=mm))
           for mm in ("auto", "float32", "bfloat16")}
    assert fps["auto"] == fps["float32"] == fps["bfloat16"]
    assert "matmul" not in fps["auto"]["training"]
    assert fingerprint("d", HamConfig(), TrainConfig(seed=1)) != fps["auto"]  # still an input

    out = tmp_path / "ham_g02.pt"
    tc = TrainConfig(glances=2, steps=4, eval_every=4, eval_batches=1, batch_size=16,
                     matmul="float32")
    train(ds, HamConfig(), tc, out, progress=False)
    from ham_learning.resume import dataset_digest

    auto_fp = fingerprint(dataset_digest(ds), HamConfig(),
                          TrainConfig(glances=2, steps=4, eval_every=4, eval_batches=1,
                                      batch_size=16, matmul="auto"))
    assert finished_metrics(out, auto_fp) is not None
    # as the shipped models were written: the dtype inside the stored fingerprint
    m = json.loads(metrics_path(out).read_text())
    m["fingerprint"]["training"]["matmul"] = "bfloat16"
    metrics_path(out).write_text(json.dumps(m))
    ckpt = torch.load(out, weights_only=True)
    ckpt["meta"]["fingerprint"]["training"]["matmul"] = "bfloat16"
    torch.save(ckpt, out)
    assert finished_metrics(out, auto_fp) is not None
    other = fingerprint(dataset_digest(ds), HamConfig(),
                        TrainConfig(glances=2, steps=5, eval_every=4, eval_batches=1,
                                    batch_size=16))
    assert finished_metrics(out, other) is None  # other inputs are still told apart


def test_the_agent_step_under_each_dtype() -> None:
    """float32: exactly the plain step; bfloat16 (autocast): the same belief within bf16
    rounding, float32 log-probabilities and state either way."""
    torch.manual_seed(0)
    model = HAM(HamConfig()).eval()
    p, pose = torch.rand(1, 256), torch.rand(1, 2) * 2 - 1
    with torch.no_grad():
        ref = model.step(model.begin(1), p, pose)
        with inference_context("float32"):
            same = model.step(model.begin(1), p, pose)
        with inference_context("bfloat16"):
            low = model.step(model.begin(1), p, pose)
    assert torch.equal(same.log_probs, ref.log_probs) and torch.equal(same.h, ref.h)
    assert low.log_probs.dtype == low.h.dtype == torch.float32
    torch.testing.assert_close(low.log_probs.exp(), ref.log_probs.exp(), atol=0.03, rtol=0)
    with pytest.raises(ValueError, match="matmul dtype must be"):
        inference_context("auto")


def test_the_shipped_models_are_finished_models_of_ham_yaml() -> None:
    """`make models` with `matmul: auto` skips every shipped model (trained when ham.yaml
    said bfloat16): the same fingerprint, on any CPU."""
    from ham_learning.paths import default_models_dir, model_name
    from ham_learning.resume import dataset_digest
    from ham_learning.train_config import load_config
    from haptic_dataset.paths import default_dataset_path

    cfg = load_config()
    digest = dataset_digest(load_dataset(default_dataset_path()))
    for glances in range(1, 11):
        for random_policy in (False, True):
            tc = TrainConfig.from_config(cfg, glances=glances, random_policy=random_policy)
            assert tc.matmul == "auto"
            path = default_models_dir() / model_name(glances, random_policy)
            assert finished_metrics(path, fingerprint(digest, HamConfig.from_config(cfg), tc)), \
                path.name
