"""Online refinement. The REINFORCE core on live-style episodes (no ROS: the glances
come from a synthetic dataset's lookup), and the agent's `refine_ham` action through the real
graph (sim + controllers + glance controller + ham_agent as processes)."""

from __future__ import annotations

import copy
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
from action_msgs.msg import GoalStatus
from ham_learning.checkpoint import load_checkpoint
from ham_learning.model import HAM, HamConfig
from ham_learning.paths import default_models_dir
from ham_learning.refine import BestSnapshot, LiveRefiner, RefineConfig
from ham_learning.train_config import TrainConfig
from ham_learning.trainer import train
from haptic_bringup.graph_spec import share_dir
from haptic_common.zones import PHI_LIMIT
from haptic_dataset.dataset import load_dataset
from haptic_dataset.lookup import GlanceTable, normalise_pressure
from haptic_dataset.synthetic import make_synthetic
from haptic_msgs.action import RefineHam


def _robot(table: GlanceTable, feels_like: tuple[int, ...] = (0, 1, 2, 3),
           seen: list | None = None):
    """label -> a glance function: the dataset's image of object `feels_like[label]`."""
    def glance_on(label: int):
        def glance(x: float, phi: float) -> np.ndarray:
            assert -1 <= x <= 1 and abs(phi) <= PHI_LIMIT + 1e-9
            if seen is not None:
                seen.append((x, phi))
            pose = torch.tensor([[x, phi / PHI_LIMIT]], dtype=torch.float32)
            return table(torch.tensor([feels_like[label]]), pose[:, 0], pose[:, 1]).numpy()[0]
        return glance
    return glance_on


def test_refiner_updates_every_batch_and_learns_on_live_style_episodes(tmp_path: Path) -> None:
    ds = load_dataset(make_synthetic(tmp_path / "syn.h5"))
    table = GlanceTable(ds)
    model = train(ds, HamConfig(), TrainConfig(glances=2, steps=60, eval_every=60,
                                               eval_batches=2), None, progress=False)["model_obj"]
    before = copy.deepcopy(model.state_dict())
    refiner = LiveRefiner(model, RefineConfig(batch=4, learning_rate=1e-3), seed=1)
    rng = np.random.default_rng(0)
    seen: list[tuple[float, float]] = []

    glance_on = _robot(table, seen=seen)  # the robot, here the dataset

    updates = []
    for _ in range(12):
        label = int(rng.integers(4))
        ep, _ = refiner.episode(glance_on(label), label, glances=2)
        assert ep.log_pi.shape == (1, 2) and ep.log_pi.requires_grad
        updates.append(refiner.add(ep, label) is not None)
    assert updates == [False, False, False, True] * 3 and refiner.updates == 3
    assert len(seen) == 24 and len(set(seen)) > 12  # sampled poses, not one repeated
    after = model.state_dict()
    for part in ("location", "classifier", "baseline", "core"):  # REINFORCE, NLL, MSE
        assert any(not torch.equal(before[k], after[k]) for k in after if k.startswith(part)), \
            part
    for bad in ({"batch": 0}, {"learning_rate": 0.0}, {"learning_rate": math.nan},
                {"reinforce_weight": -1.0}):
        with pytest.raises(ValueError):
            RefineConfig(**bad)


def test_best_snapshot_keeps_the_best_scoring_weights_and_gives_ties_to_the_later() -> None:
    model = HAM(HamConfig())
    best = BestSnapshot()
    with pytest.raises(ValueError, match="no snapshot"):
        best.restore(model)
    weights = []
    for updates, score in ((0, 0.75), (25, 0.9), (50, 0.8), (75, 0.9), (100, 0.5)):
        with torch.no_grad():
            for p in model.parameters():
                p.add_(0.01)  # a new point of the run
        weights.append(copy.deepcopy(model.state_dict()))
        kept = best.offer(score, updates, model)
        assert kept == (updates in (0, 25, 75)), updates
    assert (best.score, best.updates) == (0.9, 75)
    best.restore(model)  # the run's last point (0.5) replaced by the best (0.9, the later tie)
    assert all(torch.equal(v, weights[3][k]) for k, v in model.state_dict().items())
    assert not model.training
    with pytest.raises(ValueError, match="accuracy"):
        best.offer(1.5, 125, model)
    assert best.updates == 75  # a bad score changes nothing


def _live_accuracy(model, table: GlanceTable, feels_like: tuple[int, ...]) -> float:
    """64 greedy 1-glance identifications on the robot of `_robot` (batched, the model's own
    episode API; the images normalised as the refiner normalises the robot's)."""
    labels = torch.from_numpy(np.random.default_rng(9).integers(4, size=64))
    robot = torch.tensor(feels_like)

    def sensor(lab: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        return normalise_pressure(table(robot[lab], pose[:, 0], pose[:, 1]))

    with torch.inference_mode():
        ep = model(sensor, labels, 1, greedy=True)
    return float((ep.log_probs.argmax(-1) == labels).float().mean())


def test_refinement_learns_what_the_robot_feels_where_the_dataset_differs(
        tmp_path: Path) -> None:
    """A robot whose glances differ from the dataset (here each object feels like another one
    of the dataset: a permutation). The dataset-trained model is fooled; refinement on the
    robot's own glances, at the default settings, learns what the robot feels (at the old
    learning rate, 1e-4, the same 800 glances gave 0.58)."""
    ds = load_dataset(make_synthetic(tmp_path / "syn.h5"))
    table = GlanceTable(ds)
    model = train(ds, HamConfig(), TrainConfig(glances=1, steps=300, eval_every=300,
                                               eval_batches=2), None, progress=False)["model_obj"]

    feels_like = (1, 2, 3, 0)
    assert _live_accuracy(model, table, (0, 1, 2, 3)) >= 0.8  # the dataset's own robot
    assert _live_accuracy(model, table, feels_like) <= 0.3  # fooled by the permutation
    glance_on = _robot(table, feels_like)
    refiner = LiveRefiner(model, RefineConfig(), seed=2)
    rng = np.random.default_rng(1)
    for _ in range(800):  # 400 gave 0.84
        label = int(rng.integers(4))
        ep, _ = refiner.episode(glance_on(label), label, glances=1)
        refiner.add(ep, label)
    after = _live_accuracy(model, table, feels_like)
    print(f"live accuracy after 800 glances: {after:.3f}")
    assert after >= 0.9


@pytest.fixture
def agent(ros_graph, tmp_path: Path):
    g = ros_graph
    g.start_glance_stack()
    g.start("ham_agent", "ham_agent", "ham_agent_node",
            params=[share_dir("ham_agent") / "config/ham_agent.yaml"],
            parameters={"train_dir": str(tmp_path / "refined")})
    return g


def test_refine_action_runs_live_episodes_and_serves_the_refined_model(agent,
                                                                      tmp_path: Path) -> None:
    g = agent
    refine = g.action_client(RefineHam, "refine_ham", timeout=30)
    feedback: list = []
    goal = RefineHam.Goal(zone="zone_1", glances=1, budget=6, batch=3, jitter_xy=0.01,
                          jitter_yaw=math.radians(5), eval_presentations=1, seed=3,
                          learning_rate=1e-3, validation_presentations=1, validate_every=1)
    res, status = g.run_action(refine, goal, timeout=400,
                               feedback=lambda m: feedback.append(m.feedback))
    assert res.success and status == GoalStatus.STATUS_SUCCEEDED, res.message
    assert res.episodes == 6 and res.glances_used == 6 and res.updates == 2
    assert 0 <= res.accuracy_before <= 1 and 0 <= res.accuracy_after <= 1
    assert res.accuracy_before >= 0.75  # the shipped 1-glance model, live, greedy
    phases = [f.phase for f in feedback]
    validate, refine_3 = ["validate"] * 4, ["refine"] * 3
    assert phases == (["eval_before"] * 4 + validate + refine_3 + validate + refine_3 + validate
                      + ["eval_after"] * 4), phases
    assert res.validation_glances == 12  # 4 placements at updates 0, 1 and 2
    # the served snapshot is the best-scoring of the three (a tie goes to the later)
    scores = [f.accuracy for f in feedback if f.phase == "validate"][3::4]
    assert res.validation_accuracy == pytest.approx(max(scores))
    assert res.served_updates == max(u for u, v in enumerate(scores) if v == max(scores))
    ckpt = Path(res.checkpoint)
    assert ckpt == tmp_path / "refined" / "ham_g01.pt" and ckpt.is_file()
    refined, meta = load_checkpoint(ckpt)
    shipped, _ = load_checkpoint(default_models_dir() / "ham_g01.pt")
    assert meta["refined"]["budget"] == 6 and meta["updates"] == res.served_updates
    assert meta["refined"]["total_updates"] == 2
    same = [torch.equal(a, b) for a, b in zip(refined.state_dict().values(),
                                              shipped.state_dict().values(), strict=True)]
    assert all(same) if res.served_updates == 0 else not all(same)
    # without validation: the last point served
    res, status = g.run_action(refine, RefineHam.Goal(zone="zone_1", glances=1, budget=3,
                                                      batch=3, seed=4), timeout=200)
    assert res.success and status == GoalStatus.STATUS_SUCCEEDED, res.message
    assert (res.updates, res.served_updates, res.validation_glances) == (1, 1, 0)
    assert load_checkpoint(ckpt)[1]["updates"] == 1
    for bad, why in ((RefineHam.Goal(zone="zone_1", glances=1, budget=0), "budget"),
                     (RefineHam.Goal(zone="zone_1", glances=0, budget=10), "glances"),
                     (RefineHam.Goal(zone="zone_9", glances=1, budget=2), "zone_9"),
                     (RefineHam.Goal(zone="zone_1", glances=1, budget=2, jitter_xy=0.5),
                      "jitter"),
                     (RefineHam.Goal(zone="zone_1", glances=1, budget=2,
                                     validation_presentations=2**32 - 1),
                      "validation_presentations")):
        res, status = g.run_action(refine, bad, timeout=60)
        assert not res.success and why in res.message, res.message
        assert status == GoalStatus.STATUS_ABORTED and res.glances_used == 0
    # the same refusal through refine_cli (what `haptic_launch refine` runs), and its own
    # argument checks
    from haptic_bringup.processes import resolve_executable

    cli = [str(resolve_executable("ham_agent", "refine_cli"))]
    out = subprocess.run([*cli, "--zone", "zone_9", "--glances", "1", "--budget", "2",
                          "--eval", "0"], env=g.env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 1 and "zone_9" in out.stderr, (out.stdout, out.stderr)
    out = subprocess.run([*cli, "--jitter", "0.01"], env=g.env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and "DXY_M,DYAW_DEG" in out.stderr, out.stderr


def test_the_refine_graph_runs_refine_cli_on_the_whole_stack() -> None:
    from haptic_bringup.graph_spec import load_graph

    graph = load_graph("refine")
    names = [n.name for n in graph.nodes]
    assert names[:4] == ["haptic_sim", "cartesian_impedance_controller", "glance_controller",
                         "ham_agent"]
    cli = graph.nodes[-1]
    assert cli.executable == "refine_cli" and cli.on_exit == "shutdown"
