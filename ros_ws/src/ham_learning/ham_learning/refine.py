"""Online refinement (the paper's transfer-learning future work): REINFORCE on live glances.

A dataset-trained HAM keeps learning from episodes run on the robot itself: the same step API
(`begin`, `next_pose`, `step`) and the same loss (`ham_loss`: NLL + baseline + REINFORCE) as
training on the cache, with each glance's pressure image from the robot instead of the nearest
dataset entry. Episodes are collected one by one (each costs real glances) and the model is
updated every `batch` episodes. No ROS here: the agent node's `refine_ham` action gives the
glances (`glance(x, phi) -> image`).

One REINFORCE run's end point swings with its chance draws (through the graph, five runs of the
1-glance model in zone_2 ended at 88.8-98.8 %), so the node scores snapshots on a fixed set of
validation placements and serves the best one (`BestSnapshot`), not the last.

`RefineSession` is the whole run (placements, episodes, updates, validation, evaluation) over an
`EpisodeRunner` that glances: the agent node's runner uses its own robot stack, one episode
after another; haptic_bringup's `refine_cluster` spreads each update's episodes over N robot
stacks on a Ray cluster. Every episode's placement and pose noise are drawn up front, in the
order a one-by-one run draws them, and the stacks only glance where the policy sends them
(`policy_episode`, no gradients); the learner replays each recorded episode with gradients
(`LiveRefiner.replay`). So the result is the same for every N, N = 1 included.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from haptic_common.zones import PHI_LIMIT
from haptic_dataset.lookup import normalise_pressure

from .arithmetic import inference_context
from .checkpoint import save_checkpoint
from .model import HAM, Episode, Losses, ham_loss

MAX_JITTER_XY = 0.05  # m: placement jitter beyond this could leave the zone
# (x, phi [rad]) -> the 16x16 pressure image of the glance there (all zero for a failed one)
Glance = Callable[[float, float], np.ndarray]


@dataclass
class RefineConfig:
    batch: int = 8  # episodes per update
    # Adam. In 800 live glances (plain loop, zone_2, +-1 cm +-5 deg, the 1-glance model)
    # 1e-4 moved nothing, 1e-3 gave 90 -> 96.5-97.7 % in three runs; through the graph, three
    # runs gave 88.4 -> 90.3, 96.9 and 98.1 %, and 2000 glances 98.8 and 88.8 % (seeds 0 and
    # 5, the last snapshot served; docs/results.md, "Online refinement": a run's snapshots
    # swing, hence BestSnapshot)
    learning_rate: float = 1e-3
    reinforce_weight: float = 1.0
    baseline_weight: float = 1.0

    def __post_init__(self) -> None:
        if int(self.batch) != self.batch or self.batch < 1:
            raise ValueError(f"batch must be an integer >= 1, got {self.batch}")
        for name in ("learning_rate", "reinforce_weight", "baseline_weight"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v >= 0.0) or (name == "learning_rate" and v <= 0.0):
                raise ValueError(f"{name} must be finite and > 0 (weights >= 0), got {v}")


class LiveRefiner:
    """Collects live episodes and updates the model every `batch` of them."""

    def __init__(self, model: HAM, cfg: RefineConfig, seed: int = 0,
                 matmul: str = "float32") -> None:
        self.model, self.cfg, self.matmul = model, cfg, matmul
        self.opt = torch.optim.Adam(model.parameters(), lr=cfg.learning_rate)
        self.gen = torch.Generator().manual_seed(seed)
        self._episodes: list[Episode] = []
        self._labels: list[int] = []
        self.updates = 0

    def draw_noise(self, glances: int) -> np.ndarray:
        """One episode's pose draws (glances, 2), as its glances would draw them in turn."""
        return torch.cat([torch.randn((1, 2), generator=self.gen)
                          for _ in range(glances)]).numpy()

    def episode(self, glance: Glance, label: int, glances: int) -> tuple[Episode, bool]:
        """One live episode with the sampled policy (gradients kept); and whether it was
        right."""
        noise = self.draw_noise(glances)
        return self.replay(policy_episode(self.model, glance, noise, self.matmul), label,
                           noise)

    def replay(self, record: EpisodeRecord, label: int, noise: np.ndarray
               ) -> tuple[Episode, bool]:
        """The recorded episode again, with gradients: the same poses (checked: a record of
        another model or other draws is refused) and the glances' recorded images."""
        m = self.model
        m.train()
        state = m.begin(1)
        log_pi, baselines, poses = [], [], []
        for t in range(len(noise)):
            pose, lp, base = m.next_pose(state, noise=torch.from_numpy(noise[t:t + 1]))
            if not np.allclose(pose[0].detach().numpy(), record.poses[t], atol=1e-5, rtol=0):
                raise ValueError(f"recorded glance {t} at {record.poses[t].tolist()}, the "
                                 f"model's pose is {pose[0].tolist()}: not this model's episode")
            img = np.asarray(record.images[t], dtype=np.float32).reshape(1, -1)
            with inference_context(self.matmul):
                state = m.step(state, normalise_pressure(torch.from_numpy(img)), pose,
                               classify=False)
            log_pi.append(lp)
            baselines.append(base)
            poses.append(pose)
        final = m.classify(state.h)
        ep = Episode(final, final[:, None], torch.stack(log_pi, 1), torch.stack(baselines, 1),
                     torch.stack(poses, 1))
        return ep, int(final.argmax(-1)) == label

    def add(self, ep: Episode, label: int) -> Losses | None:
        """Keep an episode; every `batch` episodes, one Adam step on their summed loss."""
        self._episodes.append(ep)
        self._labels.append(label)
        if len(self._episodes) < self.cfg.batch:
            return None
        eps, labels = self._episodes, torch.tensor(self._labels)
        self._episodes, self._labels = [], []
        batch = Episode(*(torch.cat([getattr(e, f) for e in eps]) for f in
                          ("log_probs", "log_probs_by_glance", "log_pi", "baselines", "poses")))
        losses = ham_loss(batch, labels, reinforce_weight=self.cfg.reinforce_weight,
                          baseline_weight=self.cfg.baseline_weight)
        self.opt.zero_grad(set_to_none=True)
        losses.total.backward()
        self.opt.step()
        self.updates += 1
        self.model.eval()
        return losses


@dataclass
class BestSnapshot:
    """The best-scoring snapshot of a model so far (its weights copied), for serving the best
    validated point of a refinement rather than wherever the last update left it. A tie goes to
    the later snapshot: on the same placements it is no worse, and it has seen more of the zone."""

    score: float = -1.0
    updates: int = -1
    state: dict[str, torch.Tensor] = field(default_factory=dict, repr=False)

    def offer(self, score: float, updates: int, model: HAM) -> bool:
        """Keep `model`'s weights if `score` is at least the best so far; True if kept."""
        if not 0.0 <= score <= 1.0:
            raise ValueError(f"a validation score is an accuracy in [0, 1], got {score}")
        if score < self.score:
            return False
        self.score, self.updates = float(score), int(updates)
        self.state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        return True

    def restore(self, model: HAM) -> None:
        """Load the kept weights into `model` (eval mode)."""
        if not self.state:
            raise ValueError("no snapshot offered yet")
        model.load_state_dict(self.state)
        model.eval()


@dataclass
class EpisodeRecord:
    """What a robot stack returns for one episode: each glance's pose (normalised x,
    phi / 0.3 pi) and pressure image (all zero for a failed glance)."""

    poses: np.ndarray  # (T, 2) float32
    images: np.ndarray  # (T, 16, 16) float32


@torch.no_grad()
def policy_episode(model: HAM, glance: Glance, noise: np.ndarray,
                   matmul: str = "float32") -> EpisodeRecord:
    """Glance where the sampled policy sends it, with the pose draws `noise` (T, 2); no
    gradients (a robot stack runs this; the learner replays it)."""
    state = model.begin(1)
    poses, images = [], []
    for t in range(len(noise)):
        pose, _, _ = model.next_pose(state, noise=torch.from_numpy(np.asarray(noise[t:t + 1])))
        x, phi = float(pose[0, 0]), float(pose[0, 1]) * PHI_LIMIT
        img = np.asarray(glance(x, phi), dtype=np.float32).reshape(16, 16)
        with inference_context(matmul):
            state = model.step(state, normalise_pressure(torch.from_numpy(img.reshape(1, -1))),
                               pose, classify=False)
        poses.append(pose[0].numpy().astype(np.float32))
        images.append(img)
    return EpisodeRecord(np.stack(poses), np.stack(images))


@torch.no_grad()
def greedy_answer(model: HAM, glance: Glance, glances: int, matmul: str = "float32") -> int:
    """A greedy identification (the location net's mean poses): the class index."""
    state = model.begin(1)
    for _ in range(glances):
        pose, _, _ = model.next_pose(state, greedy=True)
        img = np.asarray(glance(float(pose[0, 0]), float(pose[0, 1]) * PHI_LIMIT),
                         dtype=np.float32).reshape(1, -1)
        with inference_context(matmul):
            state = model.step(state, normalise_pressure(torch.from_numpy(img)), pose)
    return int(state.log_probs.argmax())


@dataclass(frozen=True)
class Placement:
    """Object `obj` (class index) placed off the zone centre by dx, dy (m) and turned dyaw
    (rad)."""

    obj: int
    dx: float = 0.0
    dy: float = 0.0
    dyaw: float = 0.0


@dataclass(frozen=True)
class EpisodeJob:
    placement: Placement
    noise: np.ndarray  # (T, 2): the episode's pose draws


class EpisodeRunner(Protocol):
    """Runs episodes and identifications on robots. `model` is the learner's current model:
    a runner on other machines sends its weights along. `done(i, ...)` is called as item i
    finishes (progress; any order)."""

    def episodes(self, model: HAM, jobs: Sequence[EpisodeJob],
                 done: Callable[[int], None]) -> list[EpisodeRecord]: ...

    def answers(self, model: HAM, placements: Sequence[Placement], glances: int,
                done: Callable[[int, int], None]) -> list[int]: ...


class RefineCancelled(Exception):
    """The session stopped between two batches (its state so far is kept)."""


@dataclass
class RefineResult:
    accuracy_before: float = float("nan")
    accuracy_after: float = float("nan")
    episodes: int = 0
    glances_used: int = 0
    updates: int = 0
    train_accuracy: float = 0.0
    served_updates: int = 0
    validation_accuracy: float = float("nan")
    validation_glances: int = 0


@dataclass
class RefineSession:
    """One refinement run of `model` (refined in place) for `classes` objects.

    Placements: objects uniform, offsets uniform within +-jitter_xy (m), yaw within
    +-jitter_yaw (rad), drawn from `seed`'s stream; validation placements from their own
    stream, fixed for the run. `checkpoint(model, updates)` is called for each snapshot to
    keep (the best-validated one, or every `checkpoint_every` updates without validation);
    `feedback(phase, accuracy)` after each batch or scoring; `cancelled()` is asked between
    batches (RefineCancelled)."""

    model: HAM
    classes: int
    glances: int
    budget: int
    cfg: RefineConfig = field(default_factory=RefineConfig)
    jitter_xy: float = 0.0
    jitter_yaw: float = 0.0
    seed: int = 0
    eval_presentations: int = 10
    validation_presentations: int = 15
    validate_every: int = 25
    checkpoint_every: int = 10
    matmul: str = "float32"
    result: RefineResult = field(default_factory=RefineResult)

    def __post_init__(self) -> None:
        if not 1 <= self.glances <= 10:
            raise ValueError(f"glances must be in 1..10, got {self.glances}")
        if self.budget < self.glances:
            raise ValueError(f"budget must cover at least one episode ({self.glances} "
                             f"glances), got {self.budget}")
        if self.validate_every < 1 or self.checkpoint_every < 1:
            raise ValueError("validate_every and checkpoint_every must be >= 1")
        if not (0.0 <= self.jitter_xy <= MAX_JITTER_XY and 0.0 <= self.jitter_yaw <= np.pi):
            raise ValueError(f"jitter must be in [0, {MAX_JITTER_XY}] m and [0, pi] rad, got "
                             f"{self.jitter_xy}, {self.jitter_yaw}")
        self.refiner = LiveRefiner(self.model, self.cfg, seed=self.seed, matmul=self.matmul)
        self.rng = np.random.default_rng(self.seed)
        vrng = np.random.default_rng([self.seed, 1])  # apart from the refinement's stream
        self.validation = [self._draw(o, vrng) for _ in range(self.validation_presentations)
                           for o in range(self.classes)]
        self.best = BestSnapshot()
        self.running = 0.0

    def _draw(self, o: int, r: np.random.Generator) -> Placement:
        dx, dy = (float(v) for v in r.uniform(-self.jitter_xy, self.jitter_xy, 2))
        return Placement(o, dx, dy, float(r.uniform(-self.jitter_yaw, self.jitter_yaw)))

    def score(self, runner: EpisodeRunner, placements: Sequence[Placement], phase: str,
              feedback: Callable[[str, float], None]) -> float:
        """Greedy identifications on `placements`: the accuracy (feedback: the accuracy so
        far, per answer)."""
        if not placements:
            return float("nan")
        hits, seen = 0, 0

        def done(i: int, answer: int) -> None:
            nonlocal hits, seen
            hits, seen = hits + int(answer == placements[i].obj), seen + 1
            feedback(phase, hits / seen)

        got = runner.answers(self.model, placements, self.glances, done)
        return sum(int(a == p.obj) for a, p in zip(got, placements, strict=True)) / len(got)

    def evaluate(self, runner: EpisodeRunner, phase: str,
                 feedback: Callable[[str, float], None]) -> float:
        """On fresh placements from the refinement's stream."""
        return self.score(runner, [self._draw(o, self.rng)
                                   for _ in range(self.eval_presentations)
                                   for o in range(self.classes)], phase, feedback)

    def validate(self, runner: EpisodeRunner, checkpoint: Callable[[HAM, int], None],
                 feedback: Callable[[str, float], None]) -> None:
        accuracy = self.score(runner, self.validation, "validate", feedback)
        self.result.validation_glances += self.glances * len(self.validation)
        self._validated_at = self.refiner.updates
        if self.best.offer(accuracy, self.refiner.updates, self.model):
            checkpoint(self.model, self.refiner.updates)

    def run(self, runner: EpisodeRunner, checkpoint: Callable[[HAM, int], None],
            feedback: Callable[[str, float], None] = lambda _p, _a: None,
            cancelled: Callable[[], bool] = lambda: False) -> RefineResult:
        res, n, refiner = self.result, self.glances, self.refiner
        self._validated_at = -1
        res.accuracy_before = self.evaluate(runner, "eval_before", feedback)
        if self.validation:
            self.validate(runner, checkpoint, feedback)
        total = self.budget // n
        right = 0

        def ran(_i: int) -> None:  # counted as they finish, replayed in order below
            res.episodes, res.glances_used = res.episodes + 1, res.glances_used + n
            feedback("refine", 0.0)

        while res.episodes < total:
            if cancelled():
                raise RefineCancelled(res.episodes)
            size = min(self.cfg.batch - len(refiner._episodes), total - res.episodes)
            jobs = []
            for _ in range(size):  # the draws in the order a one-by-one run makes them
                placement = self._draw(int(self.rng.integers(self.classes)), self.rng)
                jobs.append(EpisodeJob(placement, refiner.draw_noise(n)))
            first = res.episodes
            records = runner.episodes(self.model, jobs, ran)
            res.episodes, res.glances_used = first + len(jobs), (first + len(jobs)) * n
            updated = False
            for k, (job, rec) in enumerate(zip(jobs, records, strict=True)):
                ep, ok = refiner.replay(rec, job.placement.obj, job.noise)
                right += ok
                self.running = (float(ok) if first + k == 0
                                else 0.9 * self.running + 0.1 * float(ok))
                updated = refiner.add(ep, job.placement.obj) is not None or updated
            res.updates, res.train_accuracy = refiner.updates, right / res.episodes
            if updated and self.validation and refiner.updates % self.validate_every == 0:
                self.validate(runner, checkpoint, feedback)
            elif (updated and not self.validation
                  and refiner.updates % self.checkpoint_every == 0):
                checkpoint(self.model, refiner.updates)
        if self.validation:
            if self._validated_at != refiner.updates:
                self.validate(runner, checkpoint, feedback)  # the end point is a candidate
            self.best.restore(self.model)
            res.served_updates, res.validation_accuracy = self.best.updates, self.best.score
        else:
            res.served_updates = refiner.updates
        res.accuracy_after = self.evaluate(runner, "eval_after", feedback)
        return res


class RefinedCheckpoint:
    """Where a refinement keeps its model: the base model's metadata plus what refined it
    (`refined`: zone, budget, jitter, learning settings, seed, validation, stacks, accuracies),
    a snapshot whenever the session asks (`snapshot`, its checkpoint callback) and the served
    model at the end (`finish`). The agent's refine_ham and refine_cluster both write it."""

    def __init__(self, path: Path, meta: Mapping[str, Any], session: RefineSession, zone: str,
                 stacks: int = 1, **extra: Any) -> None:
        self.path, self.session = Path(path), session
        s = session
        self.meta = {**meta, "refined": {
            "zone": zone, "budget": s.budget, "jitter_xy": s.jitter_xy,
            "jitter_yaw": s.jitter_yaw, "batch": s.cfg.batch, "lr": s.cfg.learning_rate,
            "seed": s.seed, "validation_presentations": s.validation_presentations,
            "validate_every": s.validate_every, "stacks": stacks, **extra}}

    def snapshot(self, model: HAM, updates: int) -> None:
        self.meta["refined"]["accuracy_before"] = self.session.result.accuracy_before
        save_checkpoint(self.path, model, {**self.meta, "updates": updates})

    def finish(self, model: HAM, r: RefineResult) -> None:
        """The served model (the best-validated snapshot, or the last) with the run's
        figures."""
        refined = self.meta["refined"]
        refined.update(accuracy_before=r.accuracy_before, accuracy_after=r.accuracy_after,
                       total_updates=r.updates)
        if self.session.validation:
            refined["validation_accuracy"] = r.validation_accuracy
        save_checkpoint(self.path, model, {**self.meta, "updates": r.served_updates})

    def kept(self) -> bool:
        """After a cancel: whether a snapshot was written (the best-validated, or the last
        of every `checkpoint_every` updates)."""
        s = self.session
        return self.path.is_file() and (bool(s.validation)
                                        or s.refiner.updates >= s.checkpoint_every)
