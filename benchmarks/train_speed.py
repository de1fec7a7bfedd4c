"""Training speed of the HAM: 5000 steps x batch 64 x 10 glances on this CPU, per gradient mode
and matmul setting.

For each gradient mode (`full`: backprop through every glance; `last_glance`: through the last
one, the earlier glances' LSTM state an input) and each matmul setting (`auto`, as ham.yaml
ships it, resolved on this CPU by ham_learning.arithmetic; `float32`; `bfloat16`), side by side:

  train      the real Trainer.step (policy sampling, dataset lookup, REINFORCE + NLL +
             baseline losses, fused Adam) on the shipped dataset (or the synthetic one if
             absent); wall and CPU seconds of the timed steps
  accuracy   the trained model's offline accuracy (evaluate_policy, float32: the paper's
             protocol, 100 balanced batches of 64, as ham_eval), after the last glance and
             after glance 8
  bare       the same network arithmetic (HAM.fast_glance on the same weights and dtype,
             the same gradient mode) forward + backward for the glances on fixed random
             inputs and a fused Adam step, no sampling, lookup or RL losses: the floor
ratio = train steps/s / bare steps/s (1.0: the RL machinery costs nothing on top);
auto_vs_best = auto's train steps/s / the faster explicit dtype's (the goal: >= 0.9).
It prints the CPU (model, torch's capability report, AMX-BF16) and what auto chose.

Run: .venv/bin/python benchmarks/train_speed.py [--steps 5000] [--glances 10]
         [--modes full,last_glance] [--matmul auto,float32,bfloat16]
Timing runs share the CPU: wrap them in `flock /tmp/haptic_bench.lock ...`.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if "haptic_bringup" not in os.environ.get("AMENT_PREFIX_PATH", ""):  # re-exec in the ROS env
    os.execv(str(REPO / "tools" / "ros_env.sh"),
             [str(REPO / "tools" / "ros_env.sh"), sys.executable, *sys.argv])

import torch  # noqa: E402
from ham_learning.arithmetic import SETTINGS, cpu_arithmetic, resolve_matmul  # noqa: E402
from ham_learning.model import GRADIENT_MODES, HAM, HamConfig  # noqa: E402
from ham_learning.train_config import TrainConfig, load_config  # noqa: E402
from ham_learning.trainer import Trainer  # noqa: E402
from haptic_common.machine import cpu_model  # noqa: E402
from haptic_dataset.dataset import load_dataset  # noqa: E402
from haptic_dataset.lookup import GlanceTable  # noqa: E402
from haptic_dataset.paths import default_dataset_path  # noqa: E402
from haptic_dataset.synthetic import make_synthetic  # noqa: E402


def bare(model_cfg: HamConfig, tc: TrainConfig, steps: int) -> float:
    """Seconds for `steps` steps of the network alone (see the module docstring)."""
    torch.set_num_threads(tc.threads)
    model = HAM(model_cfg)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, fused=True)
    b = tc.batch_size
    p = torch.rand(b, 256) / 256
    pose = torch.rand(b, 2) * 2 - 1
    labels = torch.randint(0, model_cfg.classes, (b,))
    t0 = time.perf_counter()
    for _ in range(steps):
        w = model.rollout_weights(resolve_matmul(tc.matmul).dtype, b)
        h, c = model.initial_state(b)
        for t in range(tc.glances):
            with torch.set_grad_enabled(tc.gradient == "full" or t == tc.glances - 1):
                h, c = model.fast_glance(w, p, pose, h, c)
        loss = torch.nn.functional.nll_loss(model.classify(h), labels, reduction="sum")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return time.perf_counter() - t0


def run_mode(table: GlanceTable, model_cfg: HamConfig, tc: TrainConfig, steps: int,
             bare_steps: int) -> dict[str, float]:
    trainer = Trainer(table, model_cfg, tc)
    for _ in range(20):  # warm-up (allocator, kernels); part of the training, not timed
        trainer.step()
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        trainer.step()
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    ev = trainer.evaluate()  # float32, eval_batches balanced batches
    bare_sps = bare_steps / bare(model_cfg, tc, bare_steps)
    sps = steps / seconds
    return {"seconds": seconds, "cpu_seconds": cpu, "steps_per_second": sps,
            "bare_steps_per_second": bare_sps, "ratio": sps / bare_sps,
            "accuracy": ev["accuracy"],
            "accuracy_g8": ev["accuracy_by_glance"][min(8, tc.glances) - 1]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--glances", type=int, default=10)
    parser.add_argument("--bare-steps", type=int, default=500)
    parser.add_argument("--modes", default=",".join(GRADIENT_MODES),
                        help="comma-separated gradient modes (default: both)")
    parser.add_argument("--matmul", default=",".join(SETTINGS),
                        help="comma-separated matmul settings (default: auto,float32,bfloat16)")
    args = parser.parse_args()
    modes = [m for m in args.modes.split(",") if m]
    if not modes or set(modes) - set(GRADIENT_MODES):
        parser.error(f"--modes: a comma-separated subset of {GRADIENT_MODES}")
    settings = [m for m in args.matmul.split(",") if m]
    if not settings or set(settings) - set(SETTINGS):
        parser.error(f"--matmul: a comma-separated subset of {SETTINGS}")
    path = default_dataset_path()
    if path.is_file():
        ds, source = load_dataset(path), "shipped"
    else:
        tmp = Path(tempfile.mkdtemp()) / "synthetic.h5"
        ds, source = load_dataset(make_synthetic(tmp)), "synthetic"
    cfg = load_config()
    model_cfg, table = HamConfig.from_config(cfg), GlanceTable(ds)
    auto = resolve_matmul("auto")
    print(f"CPU {cpu_model()}: {cpu_arithmetic().describe()}; auto -> {auto.dtype}",
          flush=True)
    results, tc = {}, None
    for mode in modes:
        for setting in settings:
            tc = TrainConfig.from_config(cfg, glances=args.glances, steps=args.steps,
                                         gradient=mode, matmul=setting)
            r = results[f"{mode}_{setting}"] = run_mode(table, model_cfg, tc, args.steps,
                                                        args.bare_steps)
            dtype = resolve_matmul(setting).dtype
            print(f"{mode:>11} {setting:>8} ({dtype}): {args.steps} steps x {tc.batch_size} x "
                  f"{args.glances} glances in {r['seconds']:.1f} s wall, "
                  f"{r['cpu_seconds']:.1f} s CPU ({r['steps_per_second']:.1f} steps/s; bare "
                  f"{r['bare_steps_per_second']:.1f}, ratio {r['ratio']:.2f}); accuracy "
                  f"{r['accuracy'] * 100:.2f} % after {args.glances} glances, "
                  f"{r['accuracy_g8'] * 100:.2f} % after 8", flush=True)
    extra = []
    for mode in modes:
        explicit = [results[f"{mode}_{d}"]["steps_per_second"] for d in ("float32", "bfloat16")
                    if f"{mode}_{d}" in results]
        if f"{mode}_auto" in results and explicit:
            best = max(explicit)
            auto_sps = results[f"{mode}_auto"]["steps_per_second"]
            extra.append(f"{mode}_auto_vs_best={auto_sps / best:.3f}")
    print(f"dataset {source} ({ds.size} entries), torch {torch.__version__}, "
          f"{tc.threads} thread(s), optimizer {tc.optimizer}, auto: {auto.reason}, "
          f"load average {os.getloadavg()[0]:.2f}")
    fields = " ".join(f"{m}_{k}={v:.4f}" if k.startswith("accuracy") else f"{m}_{k}={v:.2f}"
                      for m, r in results.items() for k, v in r.items())
    print(f"RESULT {fields} {' '.join(extra)} glances={args.glances} batch={tc.batch_size} "
          f"steps={args.steps} threads={tc.threads} auto_dtype={auto.dtype} "
          f"cpu_capability={cpu_arithmetic().capability} "
          f"amx_bf16={int(cpu_arithmetic().amx_bf16)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
