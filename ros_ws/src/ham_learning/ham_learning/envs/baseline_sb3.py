"""A second learner on `HapticGlance-v0`: PPO from a maintained library on the cached env.

    python -m ham_learning.envs.baseline_sb3 --glances 3 --timesteps 300000 --seed 0

Two learners (`--learner`): `stack`, stable-baselines3 PPO ("MultiInputPolicy") on
`StackGlances`, an observation holding all of the episode's glances so far (a feed-forward
policy then sees the whole history), and `lstm`, sb3-contrib RecurrentPPO
("MultiInputLstmPolicy") on the single glance.

SB3 wants one Box action, so `FlatAction` flattens ap_gym's dict action into
Box(-1, 1, (2 + classes,)): the first two values are the glance pose, the rest are the
prediction's logits scaled by `LOGIT_SCALE` (PPO's Gaussian actions are clipped to the box,
so logits stay in [-5, 5]: up to 99.98 % on one of 4 objects). The reward is the env's own
(ap_gym: -1e-3 |pose| - normalised cross-entropy of every step's prediction). The pressure
image is L1-normalised as HAM sees it (`normalise`; `--raw-pressure` for the env's own), and
the policy's Gaussian starts narrow (log std -1.5): with raw pressure and log std 0 a
350k-step RecurrentPPO run stayed at chance (a constant prediction).

In ap_gym the prediction sent with step t's pose is scored on that step, before its glance
is seen: it is the belief after t - 1 glances. So the agent runs episodes of `glances + 1`
steps, and "accuracy after k glances" is the argmax of step k + 1's prediction, k = 1..glances
(step 1's, after none, is chance). One agent answers at every glance count, as one HAM model
evaluated after each glance does (`accuracy_by_glance` of `ham_gNN.metrics.json`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from .cached import CachedGlances, HapticGlanceEnv

LOGIT_SCALE = 5.0
PRESSURE_SCALE = 16.0  # L1-normalised images peak near 0.05: x 16 brings them near [0, 1]


def normalise(pressure: np.ndarray) -> np.ndarray:
    """The image as HAM sees it (`lookup.normalise_pressure`: L1 over the 256 taxels where
    non-zero), flattened and scaled by `PRESSURE_SCALE`."""
    p = np.asarray(pressure, np.float32).reshape(-1)
    s = p.sum()
    return (p * (PRESSURE_SCALE / s) if s > 0 else p).astype(np.float32)


class FlatAction(gym.Wrapper):
    """The dict action as one Box (pose, logits / LOGIT_SCALE); time_step as shape (1,).

    SB3's extractors cannot flatten a 0-d Box, so the observation's time step becomes (1,);
    with `normalised` the pressure image becomes `normalise`'s (256,) vector.
    """

    def __init__(self, env: HapticGlanceEnv, normalised: bool = True) -> None:
        super().__init__(env)
        n = len(env.class_names)
        self.normalised = normalised
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2 + n,), np.float32)
        spaces = dict(env.observation_space.spaces)
        spaces["time_step"] = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        if normalised:
            spaces["pressure"] = gym.spaces.Box(0.0, PRESSURE_SCALE, (256,), np.float32)
        self.observation_space = gym.spaces.Dict(spaces)

    def _obs(self, obs: dict[str, Any]) -> dict[str, Any]:
        out = {**obs, "time_step": np.asarray(obs["time_step"], np.float32).reshape(1)}
        if self.normalised:
            out["pressure"] = normalise(obs["pressure"])
        return out

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        return self._obs(obs), info

    def step(self, action: np.ndarray):
        a = np.clip(np.asarray(action, np.float32), -1.0, 1.0)
        obs, reward, term, trunc, info = self.env.step(
            {"action": a[:2], "prediction": LOGIT_SCALE * a[2:]})
        return self._obs(obs), reward, term, trunc, info


class StackGlances(gym.ObservationWrapper):
    """FlatAction's observation with the episode's last `k` glances stacked (newest first):
    pressure (k, 256), pose (k, 2), outcome one-hot (k, outcomes), zero where not yet taken,
    and the time step; a Markov observation for a feed-forward policy."""

    def __init__(self, env: FlatAction, k: int) -> None:
        super().__init__(env)
        self.k = k
        sp = env.observation_space.spaces
        self.n_out = int(sp["outcome"].n)
        npx = int(np.prod(sp["pressure"].shape))
        self.observation_space = gym.spaces.Dict({
            "pressure": gym.spaces.Box(0.0, float(sp["pressure"].high.max()), (k, npx),
                                       np.float32),
            "pose": gym.spaces.Box(-1.0, 1.0, (k, 2), np.float32),
            "outcome": gym.spaces.Box(0.0, 1.0, (k, self.n_out), np.float32),
            "time_step": sp["time_step"]})
        self._hist: dict[str, np.ndarray] = {}

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._hist = {k: np.zeros(s.shape, np.float32) for k, s in
                      self.observation_space.spaces.items() if k != "time_step"}
        return {**self._hist, "time_step": obs["time_step"]}, info

    def observation(self, obs: dict[str, Any]) -> dict[str, Any]:
        one_hot = np.zeros(self.n_out, np.float32)
        one_hot[int(obs["outcome"])] = 1.0
        new = {"pressure": np.asarray(obs["pressure"], np.float32).reshape(-1),
               "pose": np.asarray(obs["pose"], np.float32), "outcome": one_hot}
        for key, v in new.items():
            h = self._hist[key]
            h[1:] = h[:-1].copy()
            h[0] = v
        return {**{k: v.copy() for k, v in self._hist.items()}, "time_step": obs["time_step"]}


def make_vec(n_envs: int, steps: int, data: CachedGlances, seed: int, stack: int = 0,
             normalised: bool = True):
    """`n_envs` scalar envs (one shared dataset) in SB3's DummyVecEnv, seeded seed + i;
    with `stack` > 0 each observation stacks the last `stack` glances (`StackGlances`)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    def make() -> gym.Env:
        env = FlatAction(HapticGlanceEnv(steps, data), normalised)
        return StackGlances(env, stack) if stack > 0 else env

    vec = DummyVecEnv([make] * n_envs)
    vec.seed(seed)
    return vec


def evaluate(model: Any, data: CachedGlances, glances: int, episodes: int = 2000,
             n_envs: int = 50, seed: int = 12345, stack: int = 0,
             normalised: bool = True) -> dict[str, Any]:
    """Accuracy of the deterministic policy after 0..glances glances, on `episodes` episodes
    of envs seeded apart from training (objects drawn uniformly by the env)."""
    vec = make_vec(n_envs, glances + 1, data, seed, stack, normalised)
    correct = np.zeros(glances + 1)
    done_eps = 0
    rounds = -(-episodes // n_envs)
    for _ in range(rounds):  # all envs run in lockstep: episodes have a fixed length
        obs, state = vec.reset(), None
        starts = np.ones(n_envs, dtype=bool)
        for t in range(glances + 1):
            action, state = model.predict(obs, state=state, episode_start=starts,
                                          deterministic=True)
            obs, _, dones, infos = vec.step(action)
            target = np.array([i["prediction"]["target"] for i in infos])
            correct[t] += np.sum(np.argmax(action[:, 2:], axis=-1) == target)
            starts = dones
        done_eps += n_envs
    acc = (correct / done_eps).tolist()
    vec.close()
    return {"accuracy_by_glance": acc[1:], "accuracy_no_glance": acc[0], "episodes": done_eps}


LEARNERS = {"lstm": "sb3-contrib RecurrentPPO MultiInputLstmPolicy",
            "stack": "stable-baselines3 PPO MultiInputPolicy over StackGlances"}


def train(glances: int = 10, timesteps: int = 300_000, seed: int = 0, n_envs: int = 16,
          eval_episodes: int = 2000, threads: int = 1, data: CachedGlances | None = None,
          progress: bool = False, learner: str = "stack", normalised: bool = True,
          **ppo: Any) -> dict[str, Any]:
    """Train `learner` (RecurrentPPO, or PPO on stacked glances) for `timesteps` env steps
    and evaluate it; returns the metrics."""
    if learner not in LEARNERS:
        raise ValueError(f"learner must be one of {sorted(LEARNERS)}, got {learner!r}")
    torch.set_num_threads(threads)
    data = data or CachedGlances()
    steps = glances + 1
    stack = glances if learner == "stack" else 0
    env = make_vec(n_envs, steps, data, seed, stack, normalised)
    kwargs: dict[str, Any] = {
        "n_steps": 8 * steps, "batch_size": 8 * steps * n_envs // 4, "n_epochs": 4,
        "learning_rate": 1e-3, "gamma": 0.99, "gae_lambda": 0.95, "ent_coef": 0.0,
        "policy_kwargs": {"log_std_init": -1.5, "net_arch": [128]}}
    if learner == "lstm":
        kwargs["policy_kwargs"]["lstm_hidden_size"] = 128
    else:
        kwargs["policy_kwargs"]["net_arch"] = [256, 256]
    pk = {**kwargs["policy_kwargs"], **ppo.pop("policy_kwargs", {})}
    kwargs.update(ppo)
    kwargs["policy_kwargs"] = pk
    if learner == "lstm":
        from sb3_contrib import RecurrentPPO
        model = RecurrentPPO("MultiInputLstmPolicy", env, seed=seed, verbose=0, device="cpu",
                             **kwargs)
    else:
        from stable_baselines3 import PPO
        model = PPO("MultiInputPolicy", env, seed=seed, verbose=0, device="cpu", **kwargs)
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps, progress_bar=progress)
    train_s = time.perf_counter() - t0
    env.close()
    ev = evaluate(model, data, glances, eval_episodes, stack=stack, normalised=normalised)
    return {"learner": LEARNERS[learner], "glances": glances,
            "timesteps": int(model.num_timesteps), "episodes": int(model.num_timesteps) // steps,
            "seed": seed, "n_envs": n_envs, "train_seconds": train_s,
            "timesteps_per_second": model.num_timesteps / train_s, "logit_scale": LOGIT_SCALE,
            "pressure": f"L1-normalised x {PRESSURE_SCALE:g}" if normalised else "raw",
            "ppo": {k: v for k, v in kwargs.items()}, "eval": ev,
            "torch": torch.__version__, "model_obj": model}


def ham_reference(models_dir: Path, glances: int) -> dict[str, Any]:
    """The shipped HAM numbers: ham_gNN's final accuracy, and ham_g<glances> by glance."""
    out: dict[str, Any] = {"final": {}, "by_glance": None}
    for n in range(1, glances + 1):
        p = models_dir / f"ham_g{n:02d}.metrics.json"
        if p.is_file():
            m = json.loads(p.read_text())
            out["final"][n] = (m["final"]["accuracy"], m["train_seconds"],
                               m["training"]["steps"], m["training"]["batch_size"])
            if n == glances:
                out["by_glance"] = m["final"]["accuracy_by_glance"]
    return out


def table(m: dict[str, Any], ref: dict[str, Any]) -> str:
    g = m["glances"]
    rows = [f"| glances | HAM ham_gNN (own model each) | HAM ham_g{g:02d} after k | "
            f"{m['learner'].split(' ')[1]} after k |", "|---:|---:|---:|---:|"]
    by = ref["by_glance"] or [float("nan")] * g
    for k in range(1, g + 1):
        fin = ref["final"].get(k)
        rows.append(f"| {k} | {fin[0] * 100:.1f} % | {by[k - 1] * 100:.1f} % | "
                    f"{m['eval']['accuracy_by_glance'][k - 1] * 100:.1f} % |" if fin else
                    f"| {k} | - | {by[k - 1] * 100:.1f} % | "
                    f"{m['eval']['accuracy_by_glance'][k - 1] * 100:.1f} % |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    from ..paths import default_models_dir

    ap = argparse.ArgumentParser(prog="python -m ham_learning.envs.baseline_sb3",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--glances", type=int, default=10)
    ap.add_argument("--timesteps", type=int, default=300_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n-envs", type=int, default=16)
    ap.add_argument("--eval-episodes", type=int, default=2000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--learner", choices=sorted(LEARNERS), default="stack",
                    help="lstm: RecurrentPPO; stack: PPO on the stacked glances")
    ap.add_argument("--lr", type=float, default=1e-3, help="learning rate")
    ap.add_argument("--raw-pressure", action="store_true",
                    help="the env's raw pressure image instead of the L1-normalised one")
    ap.add_argument("--out", default=None, help="metrics JSON (and the model next to it)")
    ap.add_argument("--progress", action="store_true")
    a = ap.parse_args(argv)
    if a.glances < 1 or a.timesteps < 1 or a.n_envs < 1:
        print("baseline_sb3: error: glances, timesteps and n-envs must be >= 1", file=sys.stderr)
        return 2
    m = train(a.glances, a.timesteps, a.seed, a.n_envs, a.eval_episodes, a.threads,
              progress=a.progress, learner=a.learner, normalised=not a.raw_pressure,
              learning_rate=a.lr)
    model = m.pop("model_obj")
    ref = ham_reference(default_models_dir(), a.glances)
    print(table(m, ref))
    print(f"{m['learner']}: {m['timesteps']} timesteps ({m['episodes']} episodes of "
          f"{a.glances + 1} steps), {m['train_seconds']:.0f} s training "
          f"({m['timesteps_per_second']:.0f} steps/s), seed {a.seed}")
    if ref["final"]:
        secs = sum(v[1] for v in ref["final"].values())
        print(f"HAM: {len(ref['final'])} models, {secs:.0f} s training in all; ham_g"
              f"{a.glances:02d}: {ref['final'].get(a.glances, (0, 0))[1]:.0f} s")
    if a.out:
        out = Path(a.out)
        out.write_text(json.dumps({**m, "ham_reference": ref}, indent=1))
        model.save(out.with_suffix(".zip"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
