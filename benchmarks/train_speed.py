"""Training speed of the HAM: 5000 steps x batch 64 x 10 glances on this CPU.

  train      the real Trainer.step (policy sampling, dataset lookup, REINFORCE + NLL +
             baseline losses, Adam) on the shipped dataset (or the synthetic one if absent)
  bare       the same network's forward + backward for 10 glances on fixed random inputs,
             no sampling, lookup or RL losses: the floor set by the network's arithmetic
ratio = train steps/s / bare steps/s (1.0: the RL machinery costs nothing on top).

Run: .venv/bin/python benchmarks/train_speed.py [--steps 5000] [--glances 10]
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
from ham_agent.dataset import load_dataset  # noqa: E402
from ham_agent.lookup import GlanceTable  # noqa: E402
from ham_agent.model import HAM, HamConfig  # noqa: E402
from ham_agent.paths import default_dataset_path  # noqa: E402
from ham_agent.synthetic import make_synthetic  # noqa: E402
from ham_agent.train import TrainConfig, Trainer, load_config  # noqa: E402


def bare(steps: int, glances: int, batch: int, threads: int) -> float:
    torch.set_num_threads(threads)
    model = HAM(HamConfig())
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    p = torch.rand(batch, 256) / 256
    pose = torch.rand(batch, 2) * 2 - 1
    labels = torch.randint(0, 4, (batch,))
    t0 = time.perf_counter()
    for _ in range(steps):
        h, c = model.initial_state(batch)
        for _ in range(glances):
            h, c = model.core(model.glimpse(p, pose), (h, c))
        loss = torch.nn.functional.nll_loss(model.classify(h), labels)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--glances", type=int, default=10)
    parser.add_argument("--bare-steps", type=int, default=500)
    args = parser.parse_args()
    path = default_dataset_path()
    if path.is_file():
        ds, source = load_dataset(path), "shipped"
    else:
        tmp = Path(tempfile.mkdtemp()) / "synthetic.h5"
        ds, source = load_dataset(make_synthetic(tmp)), "synthetic"
    tc = TrainConfig.from_config(load_config(), glances=args.glances, steps=args.steps)
    trainer = Trainer(GlanceTable(ds), HamConfig.from_config(load_config()), tc)
    for _ in range(20):  # warm-up (allocator, kernels)
        trainer.step()
    t0 = time.perf_counter()
    for _ in range(args.steps):
        trainer.step()
    seconds = time.perf_counter() - t0
    bare_s = bare(args.bare_steps, args.glances, tc.batch_size, tc.threads)
    sps, bare_sps = args.steps / seconds, args.bare_steps / bare_s
    print(f"dataset {source} ({ds.size} entries), torch {torch.__version__}, "
          f"{tc.threads} thread(s), optimizer {tc.optimizer}")
    print(f"train: {args.steps} steps x {tc.batch_size} x {args.glances} glances in "
          f"{seconds:.1f} s ({sps:.1f} steps/s)")
    print(f"bare:  {bare_sps:.1f} steps/s (network forward+backward only)")
    print(f"RESULT seconds={seconds:.1f} steps_per_second={sps:.1f} "
          f"bare_steps_per_second={bare_sps:.1f} ratio={sps / bare_sps:.2f} "
          f"glances={args.glances} batch={tc.batch_size} threads={tc.threads}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
