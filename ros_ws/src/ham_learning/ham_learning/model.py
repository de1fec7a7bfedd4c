"""The Haptic Attention Model (paper Fig. 1): glimpse net -> LSTM core -> classification,
baseline and location nets. A recurrent attention model (Mnih et al. 2014) for touch.

One episode: the location net proposes a pose from the core state (the first one from the
initial state, so the first glance is learned too), the pose is sampled from a Gaussian
around it and *detached* (the environment is not differentiable; the location net learns
from REINFORCE alone), the glance's pressure comes back, and the glimpse net folds pressure
and pose into the LSTM. After the last glance the classification net names the object.
The baseline is read from the same state as the location it scores (a state-only baseline
keeps REINFORCE unbiased). Location and baseline nets read a detached core state, as in
recurrent-visual-attention: the core is shaped by the classification loss alone, the
high-variance REINFORCE and baseline gradients train only their own heads (measured: with
them flowing into the LSTM, SGD stayed at chance on the synthetic set for 1600 steps).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import torch
from torch import nn
from torch.nn import functional as F

SENSOR = 256  # 16 x 16 taxels
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)
# training rollouts (HAM.rollout): which glances the classification gradient flows through
GRADIENT_MODES = ("full", "last_glance")
# the dtype of the big matmuls (glimpse fc_2 and the LSTM gates) in a rollout
MATMUL_DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16}


@dataclass(frozen=True)
class HamConfig:
    pressure_hidden: int = 64
    pose_hidden: int = 64
    glimpse_hidden: int = 256
    core_hidden: int = 256
    classes: int = 4
    std: float | None = 0.15  # None: learned (sigmoid head)
    out_of_range: str = "clip"  # clip | resample
    resample_tries: int = 10

    def __post_init__(self) -> None:
        for f in ("pressure_hidden", "pose_hidden", "glimpse_hidden", "core_hidden", "classes"):
            if int(getattr(self, f)) < 1:
                raise ValueError(f"{f} must be >= 1")
        if self.std is not None and not 0.0 < float(self.std) <= 2.0:
            raise ValueError(f"policy std must be in (0, 2] or 'learned', got {self.std}")
        if self.out_of_range not in ("clip", "resample"):
            raise ValueError(f"out_of_range must be clip or resample, got {self.out_of_range!r}")

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> HamConfig:
        m, p = dict(cfg.get("model", {})), dict(cfg.get("policy", {}))
        std = p.get("std", 0.15)
        known = {f.name for f in fields(cls)}
        extra = (set(m) | set(p)) - known
        if extra:
            raise ValueError(f"unknown model/policy keys {sorted(extra)}")
        m.update({k: v for k, v in p.items() if k != "std"})
        return cls(**m, std=None if std == "learned" else float(std))

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _he_uniform(layer: nn.Linear) -> nn.Linear:
    """He-uniform weights, zero bias (the predecessor's initialisation)."""
    nn.init.kaiming_uniform_(layer.weight, nonlinearity="relu")
    nn.init.zeros_(layer.bias)
    return layer


class GlimpseNet(nn.Module):
    """pressure -> 64, pose -> 64, concatenated -> 256 -> 256, all ReLU."""

    def __init__(self, c: HamConfig) -> None:
        super().__init__()
        self.fc_p = _he_uniform(nn.Linear(SENSOR, c.pressure_hidden))
        self.fc_l = _he_uniform(nn.Linear(2, c.pose_hidden))
        self.fc_1 = _he_uniform(nn.Linear(c.pressure_hidden + c.pose_hidden, c.glimpse_hidden))
        self.fc_2 = _he_uniform(nn.Linear(c.glimpse_hidden, c.glimpse_hidden))

    def forward(self, pressure: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        g = torch.cat([F.relu(self.fc_p(pressure)), F.relu(self.fc_l(pose))], dim=-1)
        return F.relu(self.fc_2(F.relu(self.fc_1(g))))


class LocationNet(nn.Module):
    """Core state -> mean pose (tanh) and the policy std (fixed, or a learned sigmoid)."""

    def __init__(self, c: HamConfig) -> None:
        super().__init__()
        self.mean = nn.Linear(c.core_hidden, 2)
        self.std_head = nn.Linear(c.core_hidden, 2) if c.std is None else None
        self.fixed_std = c.std

    def forward(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean = torch.tanh(self.mean(h))
        if self.std_head is not None:
            std = torch.sigmoid(self.std_head(h)).clamp_min(1e-3)
        else:
            std = torch.full_like(mean, float(self.fixed_std))
        return mean, std


@dataclass
class Episode:
    log_probs: torch.Tensor  # (B, C) after the last glance
    log_probs_by_glance: torch.Tensor  # (B, T, C) after each glance (every_glance), else (B, 1, C)
    log_pi: torch.Tensor  # (B, T) log-density of each sampled pose (0 for a random policy)
    baselines: torch.Tensor  # (B, T) predicted reward from the state that chose each pose
    poses: torch.Tensor  # (B, T, 2) normalised (x, phi / 0.3 pi) actually glanced at


# (labels (B,), poses (B, 2)) -> pressure (B, 256): the dataset lookup or the real robot
Sensor = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


@dataclass
class EpisodeState:
    """Where an episode stands: the LSTM state and, once classified, the belief."""

    h: torch.Tensor  # (B, core_hidden)
    c: torch.Tensor
    log_probs: torch.Tensor | None = None  # (B, C) after the last glance, if classified


class HAM(nn.Module):
    def __init__(self, c: HamConfig | None = None) -> None:
        super().__init__()
        self.config = c = c or HamConfig()
        self.glimpse = GlimpseNet(c)
        self.core = nn.LSTMCell(c.glimpse_hidden, c.core_hidden)
        self.classifier = nn.Linear(c.core_hidden, c.classes)
        self.baseline = nn.Linear(c.core_hidden, 1)
        self.location = LocationNet(c)

    def initial_state(self, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
        z = torch.zeros(batch, self.config.core_hidden)
        return z, z.clone()

    def classify(self, h: torch.Tensor) -> torch.Tensor:
        # float32 log-probabilities also under a bfloat16 autocast (ham_learning.arithmetic)
        return F.log_softmax(self.classifier(h).float(), dim=-1)

    def sample_pose(self, mean: torch.Tensor, std: torch.Tensor,
                    generator: torch.Generator | None, noise: torch.Tensor | None = None
                    ) -> tuple[torch.Tensor, torch.Tensor]:
        """A pose from N(mean, std), kept in [-1, 1]; returns (detached pose, log-density).
        `noise`: the standard-normal draw to use (shape of `mean`) instead of drawing one
        from `generator` (the same pose as that draw would give); clip mode only."""
        m, s = mean.detach(), std.detach()
        if noise is not None and self.config.out_of_range == "resample":
            raise ValueError("a given noise draw needs out_of_range clip (resample draws more)")
        eps = noise if noise is not None else torch.randn(m.shape, generator=generator)
        pose = m + s * eps
        if self.config.out_of_range == "resample":
            pose = self._resample(pose, m, s, generator)
        pose = pose.clamp(-1.0, 1.0)
        # log N(pose; mean, std), written out (torch.distributions' checks cost more than
        # the whole glimpse net at this size)
        log_pi = (-0.5 * ((pose - mean) / std) ** 2 - torch.log(std) - _HALF_LOG_2PI).sum(-1)
        return pose, log_pi

    def _resample(self, pose: torch.Tensor, mean: torch.Tensor, std: torch.Tensor | float,
                  generator: torch.Generator | None) -> torch.Tensor:
        """Draw again, up to resample_tries times, the poses outside [-1, 1]."""
        for _ in range(self.config.resample_tries):
            bad = pose.abs() > 1.0
            if not bad.any():
                break
            pose = torch.where(bad, mean + std * torch.randn(mean.shape, generator=generator),
                               pose)
        return pose

    def propose(self, h: torch.Tensor, *, greedy: bool = False,
                generator: torch.Generator | None = None, noise: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """The next pose (B, 2) from core state h, and its log-density (0 when greedy)."""
        mean, std = self.location(h.detach())
        if greedy:
            return mean.detach(), torch.zeros(h.shape[0])
        return self.sample_pose(mean, std, generator, noise)

    def observe(self, pressure: torch.Tensor, pose: torch.Tensor,
                state: tuple[torch.Tensor, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """Fold one glance (normalised pressure (B, 256), pose (B, 2)) into the core state."""
        return self.core(self.glimpse(pressure, pose), state)

    # ------------------------------------------------------------------ the step API
    # One episode, glance by glance: begin -> (next_pose -> the robot or the dataset glances
    # there -> step) x N. Training (forward, on the dataset) and the online agent (the robot)
    # run exactly these calls.
    def begin(self, batch: int) -> EpisodeState:
        return EpisodeState(*self.initial_state(batch))

    def next_pose(self, state: EpisodeState, *, random_policy: bool = False,
                  greedy: bool = False, generator: torch.Generator | None = None,
                  noise: torch.Tensor | None = None
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The pose (B, 2) to glance at next (x, phi / 0.3 pi), its log-density (B,) (0 when
        greedy or random) and the baseline's predicted reward (B,) from the same state.
        `noise` (B, 2): the learned policy's standard-normal draw, given (sample_pose)."""
        if random_policy:
            b = state.h.shape[0]
            pose, lp = torch.rand((b, 2), generator=generator) * 2.0 - 1.0, torch.zeros(b)
        else:
            pose, lp = self.propose(state.h, greedy=greedy, generator=generator, noise=noise)
        return pose, lp, self.baseline(state.h.detach()).squeeze(-1)

    def step(self, state: EpisodeState, pressure: torch.Tensor, pose: torch.Tensor, *,
             classify: bool = True) -> EpisodeState:
        """Fold one glance (normalised pressure (B, 256) at `pose`) in; classify if asked."""
        h, c = self.observe(pressure, pose, (state.h, state.c))
        return EpisodeState(h, c, self.classify(h) if classify else None)

    def forward(self, sensor: Sensor, labels: torch.Tensor, glances: int, *,
                random_policy: bool = False, greedy: bool = False,
                generator: torch.Generator | None = None, every_glance: bool = False) -> Episode:
        """Run `glances` glances on the objects `labels` through `sensor`; `every_glance`
        also classifies after each glance (evaluation), not only after the last."""
        state = self.begin(labels.shape[0])
        log_pi, baselines, poses, by_glance = [], [], [], []
        for _ in range(glances):
            pose, lp, base = self.next_pose(state, random_policy=random_policy, greedy=greedy,
                                            generator=generator)
            baselines.append(base)
            state = self.step(state, sensor(labels, pose), pose, classify=every_glance)
            if every_glance:
                by_glance.append(state.log_probs)
            log_pi.append(lp)
            poses.append(pose)
        final = by_glance[-1] if every_glance else self.classify(state.h)
        lpg = torch.stack(by_glance, dim=1) if every_glance else final[:, None]
        return Episode(final, lpg, torch.stack(log_pi, 1), torch.stack(baselines, 1),
                       torch.stack(poses, 1))

    # ------------------------------------------------------------ the training rollout
    def rollout_weights(self, matmul: str = "float32", batch: int = 64) -> RolloutWeights:
        """The weights `fast_glance` multiplies with, cast once per rollout (differentiable
        casts: gradients reach the float32 parameters)."""
        if matmul not in MATMUL_DTYPES:
            raise ValueError(f"matmul must be one of {tuple(MATMUL_DTYPES)}, got {matmul!r}")
        gl, core, dt = self.glimpse, self.core, MATMUL_DTYPES[matmul]
        low = dt != torch.float32
        # the glimpse net's first layers gain from bfloat16 only in large batches (measured
        # on this CPU: slower at 64 rows, 2-4x faster at 640 and more)
        low_in = low and batch >= 256
        first = [gl.fc_p.weight, gl.fc_p.bias, gl.fc_1.weight, gl.fc_1.bias]
        cast = (lambda x: x.to(dt)) if low else (lambda x: x)
        # [W_ih W_hh] (4H, G + H): one matmul; cast before the cat (the 2 MB float32 cat
        # and its gradient's split cost ~0.3 ms a step, measured)
        big = [cast(gl.fc_2.weight), cast(gl.fc_2.bias),
               torch.cat([cast(core.weight_ih), cast(core.weight_hh)], 1),
               cast(core.bias_ih + core.bias_hh)]
        first = [x.to(dt) for x in first] if low_in else first
        return RolloutWeights(*first, gl.fc_l.weight, gl.fc_l.bias, *big,
                              dt if low else None, low_in)

    def fast_glance(self, w: RolloutWeights, pressure: torch.Tensor, pose: torch.Tensor,
                    h: torch.Tensor, cell: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """`observe` on `rollout_weights` (float32 state in and out)."""
        dt, n_h = w.dtype, h.shape[-1]
        if w.low_in:
            pressure = pressure.to(dt)
        lo = F.relu(F.linear(pose, w.wl, w.bl))
        g = torch.cat([F.relu(F.linear(pressure, w.wp, w.bp)), lo.to(dt) if w.low_in else lo],
                      -1)
        g = F.relu(F.linear(g, w.w1, w.b1))
        if dt is not None and not w.low_in:
            g = g.to(dt)
        g = F.relu(F.linear(g, w.w2, w.b2))
        gates = F.linear(torch.cat([g, h if dt is None else h.to(dt)], -1), w.wc, w.bc)
        if dt is not None:
            gates = gates.float()
        sig = torch.sigmoid(gates)  # gate order i, f, g, o (nn.LSTMCell's)
        cell = torch.addcmul(sig[:, n_h:2 * n_h] * cell, sig[:, :n_h],
                             torch.tanh(gates[:, 2 * n_h:3 * n_h]))
        return sig[:, 3 * n_h:] * torch.tanh(cell), cell

    def rollout(self, sensor: Sensor, labels: torch.Tensor, glances: int, *,
                random_policy: bool = False, generator: torch.Generator | None = None,
                gradient: str = "full", matmul: str = "float32", every_glance: bool = False,
                noise: torch.Tensor | None = None) -> Episode:
        """`forward`'s sampled episode (the same distribution, the same draws from
        `generator`), written for speed: the location and baseline heads run once on all
        glances' (detached) states after the loop, the LSTM's two matmuls are one, and
        `matmul="bfloat16"` runs the glimpse net's fc_2 and the LSTM gates in bfloat16
        (AMX; float32 weights, state and gradients).

        gradient="full": the classification gradient flows back through every glance.
        gradient="last_glance" (the predecessor's): only through the last glance; the LSTM
        state that earlier glances left is an input (detached, earlier glances run without
        autograd). The location and baseline nets read detached states in both modes, so
        their REINFORCE and MSE gradients cover every glance either way.

        `noise` (T, B, 2), optional: the standard-normal (learned policy) or uniform [0, 1)
        (random policy) draws to use instead of drawing from `generator`.
        """
        if gradient not in GRADIENT_MODES:
            raise ValueError(f"gradient must be one of {GRADIENT_MODES}, got {gradient!r}")
        c, loc = self.config, self.location
        resample = c.out_of_range == "resample" and not random_policy
        if noise is not None and (resample or noise.shape != (glances, labels.shape[0], 2)):
            raise ValueError("noise must be (glances, batch, 2) and out_of_range clip")
        grad = torch.is_grad_enabled()
        n_h, b = c.core_hidden, labels.shape[0]
        w = self.rollout_weights(matmul, b)
        if noise is None and not resample and (2 * b) % 16 == 0:
            # all glances' draws at once: the same numbers as one (B, 2) draw per glance
            # (torch's CPU normal fills blocks of 16 values, so this holds for B % 8 == 0)
            shape = (glances, b, 2)
            noise = (torch.rand(shape, generator=generator) if random_policy
                     else torch.randn(shape, generator=generator))
        h = torch.zeros(b, n_h)
        cell = torch.zeros(b, n_h)
        states, poses, by_glance = [], [], []
        for t in range(glances):
            with torch.no_grad():  # the pose: sampled from a detached state, never a path
                hd = h.detach()
                states.append(hd)
                if random_policy:
                    u = noise[t] if noise is not None else torch.rand((b, 2),
                                                                      generator=generator)
                    pose = u * 2.0 - 1.0
                else:
                    mean = torch.tanh(F.linear(hd, loc.mean.weight, loc.mean.bias))
                    std = (torch.sigmoid(F.linear(hd, loc.std_head.weight, loc.std_head.bias)
                                         ).clamp_min(1e-3) if loc.std_head is not None
                           else float(loc.fixed_std))
                    eps = noise[t] if noise is not None else torch.randn(mean.shape,
                                                                         generator=generator)
                    pose = (torch.addcmul(mean, std, eps) if isinstance(std, torch.Tensor)
                            else torch.add(mean, eps, alpha=std))
                    if resample:
                        pose = self._resample(pose, mean, std, generator)
                    pose = pose.clamp_(-1.0, 1.0)
            poses.append(pose)
            pressure = sensor(labels, pose)
            with torch.set_grad_enabled(grad and (gradient == "full" or t == glances - 1)):
                h, cell = self.fast_glance(w, pressure, pose, h, cell)
                if every_glance:
                    by_glance.append(self.classify(h))
        final = by_glance[-1] if every_glance else self.classify(h)
        lpg = torch.stack(by_glance, dim=1) if every_glance else final[:, None]
        hs, ps = torch.stack(states), torch.stack(poses)  # (T, B, H), (T, B, 2)
        baselines = self.baseline(hs).squeeze(-1).t()
        if random_policy:
            log_pi = torch.zeros(b, glances)
        else:
            mean, std = loc(hs)
            log_pi = (-0.5 * ((ps - mean) / std) ** 2 - torch.log(std)
                      - _HALF_LOG_2PI).sum(-1).t()
        return Episode(final, lpg, log_pi, baselines, ps.transpose(0, 1))


class RolloutWeights(NamedTuple):
    """`HAM.rollout_weights`: the glimpse net and the fused LSTM matmul, cast for a rollout."""

    wp: torch.Tensor
    bp: torch.Tensor
    w1: torch.Tensor
    b1: torch.Tensor
    wl: torch.Tensor
    bl: torch.Tensor
    w2: torch.Tensor
    b2: torch.Tensor
    wc: torch.Tensor  # [W_ih W_hh]
    bc: torch.Tensor  # b_ih + b_hh
    dtype: torch.dtype | None  # None: float32 throughout
    low_in: bool  # fc_p and fc_1 in `dtype` too (large batches)


@dataclass
class Losses:
    total: torch.Tensor
    nll: torch.Tensor
    baseline: torch.Tensor
    reinforce: torch.Tensor
    reward: torch.Tensor  # mean reward (= batch accuracy)


def ham_loss(ep: Episode, labels: torch.Tensor, *, random_policy: bool = False,
             reinforce_weight: float = 1.0, baseline_weight: float = 1.0,
             reduction: str = "sum") -> Losses:
    """NLL of the final classification + baseline MSE + REINFORCE with the baseline.

    Reward: 1 if the final classification is right. The advantage is detached (it scores the
    poses, it is not a path for gradients); the random policy trains the classifier only.
    `reduction="sum"` adds the episodes' losses, as the predecessor accumulated per-episode
    gradients (its lr 8e-4 is for that sum; a mean would need 64 x that).
    """
    if reduction not in ("sum", "mean"):
        raise ValueError(f"reduction must be sum or mean, got {reduction!r}")
    reduce = torch.sum if reduction == "sum" else torch.mean
    nll = F.nll_loss(ep.log_probs, labels, reduction=reduction)
    reward = (ep.log_probs.argmax(-1) == labels).float().detach()
    if random_policy:
        zero = torch.zeros(())
        return Losses(nll, nll, zero, zero, reward.mean())
    target = reward[:, None].expand_as(ep.baselines)
    mse = reduce(((ep.baselines - target) ** 2).mean(dim=1))
    advantage = (target - ep.baselines).detach()
    reinforce = reduce(-(ep.log_pi * advantage).sum(dim=1))
    total = nll + baseline_weight * mse + reinforce_weight * reinforce
    return Losses(total, nll, mse, reinforce, reward.mean())
