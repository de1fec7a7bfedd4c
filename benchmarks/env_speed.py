"""HapticGlance-v0 episodes per second: the vectorised cached env beside the scalar one.

  scalar  HapticGlanceEnv, one episode after another (reset, N steps), random poses and logits
  vector  HapticGlanceVectorEnv with --num-envs members stepping together (NEXT_STEP autoreset)
Both run the same lookup and ap_gym's loss; ratio = vector episodes/s / scalar episodes/s.
`--live`: also glances/s of the live backend through a started glance graph (sim + controllers).

Run: .venv/bin/python benchmarks/env_speed.py [--live]   (needs `make build`)
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if "haptic_bringup" not in os.environ.get("AMENT_PREFIX_PATH", ""):  # re-exec in the ROS env
    os.execv(str(REPO / "tools" / "ros_env.sh"),
             [str(REPO / "tools" / "ros_env.sh"), sys.executable, *sys.argv])

import numpy as np  # noqa: E402
from ham_learning.envs.cached import CachedGlances, HapticGlanceEnv, HapticGlanceVectorEnv  # noqa: E402


def scalar_eps(data: CachedGlances, glances: int, seconds: float) -> float:
    env, rng, done = HapticGlanceEnv(glances, data), np.random.default_rng(0), 0
    env.reset(seed=0)
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        env.reset()
        for _ in range(glances):
            env.step({"action": rng.uniform(-1, 1, 2).astype(np.float32),
                      "prediction": rng.normal(size=4).astype(np.float32)})
        done += 1
    return done / (time.perf_counter() - t0)


def vector_eps(data: CachedGlances, glances: int, num_envs: int, seconds: float) -> float:
    env, rng, done = HapticGlanceVectorEnv(num_envs, glances, data), np.random.default_rng(0), 0
    env.reset(seed=0)
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, terminated, _, _ = env.step(
            {"action": rng.uniform(-1, 1, (num_envs, 2)).astype(np.float32),
             "prediction": rng.normal(size=(num_envs, 4)).astype(np.float32)})
        done += int(terminated.sum())
    return done / (time.perf_counter() - t0)


def live_glances_per_s(glances: int) -> float:
    from ham_agent.envs.live import LiveHapticGlanceEnv
    from haptic_bringup.graph_harness import RosGraph

    g = RosGraph(Path("/tmp/haptic_glance_bench_env"))
    try:
        g.start_glance_stack()
        env = LiveHapticGlanceEnv(glances=glances, domain_id=g.domain_id)
        try:
            rng = np.random.default_rng(0)
            env.reset(seed=0)
            env.step({"action": np.zeros(2, np.float32), "prediction": np.zeros(4)})  # warm up
            env.reset()
            t0 = time.perf_counter()
            for _ in range(glances):
                env.step({"action": rng.uniform(-0.6, 0.6, 2).astype(np.float32),
                          "prediction": np.zeros(4, np.float32)})
            return glances / (time.perf_counter() - t0)
        finally:
            env.close()
    finally:
        g.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--glances", type=int, default=10)
    parser.add_argument("--num-envs", type=int, default=1024)
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--live", action="store_true", help="also the live backend's glances/s")
    args = parser.parse_args()
    data = CachedGlances()
    scalar = scalar_eps(data, args.glances, args.seconds)
    vector = vector_eps(data, args.glances, args.num_envs, args.seconds)
    live = f" live_glances_per_s={live_glances_per_s(6):.3g}" if args.live else ""
    print(f"RESULT vector_episodes_per_s={vector:.4g} scalar_episodes_per_s={scalar:.4g} "
          f"ratio={vector / scalar:.3g} glances={args.glances} num_envs={args.num_envs}{live}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
