"""Training inside the agent node. `train_ham` runs the same trainer as `ham_train`
in the running ham_agent (real processes over DDS); the node then serves the new model;
a cancelled training keeps its state; bad goals are refused."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from action_msgs.msg import GoalStatus
from ham_learning.checkpoint import load_checkpoint
from haptic_bringup.graph_spec import share_dir
from haptic_common.zones import PHI_LIMIT
from haptic_dataset.synthetic import make_synthetic
from haptic_msgs.action import IdentifyObject, TrainHam
from haptic_msgs.srv import PlaceObject


@pytest.fixture
def agent(ros_graph, tmp_path: Path):
    g = ros_graph
    g.start_glance_stack()
    g.start("ham_agent", "ham_agent", "ham_agent_node",
            params=[share_dir("ham_agent") / "config/ham_agent.yaml"],
            parameters={"train_dir": str(tmp_path / "trained")})
    return g


def test_train_action_trains_a_model_the_node_then_serves(agent, tmp_path: Path) -> None:
    g = agent
    data = make_synthetic(tmp_path / "syn.h5")  # objects obj0..obj3: not the shipped ones
    train = g.action_client(TrainHam, "train_ham", timeout=30)
    feedback: list = []
    res, status = g.run_action(train, TrainHam.Goal(dataset=str(data), glances=2, steps=120),
                               timeout=300, feedback=lambda m: feedback.append(m.feedback))
    assert res.success and status == GoalStatus.STATUS_SUCCEEDED, res.message
    ckpt = Path(res.checkpoint)
    assert ckpt == tmp_path / "trained" / "ham_g02.pt" and ckpt.is_file()
    assert len(res.accuracy_by_glance) == 2 and all(0 <= a <= 1 for a in res.accuracy_by_glance)
    assert res.accuracy_by_glance[-1] > 0.4  # 120 steps on the synthetic set beat chance
    steps = [f.step for f in feedback]
    assert steps == sorted(steps) and steps[-1] == 120 and len(steps) >= 4
    assert all(f.steps == 120 for f in feedback) and feedback[-1].accuracy > 0
    # served at once: identify_object with 2 glances answers with the new model's classes
    # and takes its first (greedy) pose
    model, meta = load_checkpoint(ckpt)
    with torch.inference_mode():
        pose, _, _ = model.next_pose(model.begin(1), greedy=True)
    place = g.client(PlaceObject, "sim/place_object", timeout=30)
    assert g.call(place, PlaceObject.Request(object="cuboid", zone="zone_1")).success
    ident = g.action_client(IdentifyObject, "identify_object", timeout=30)
    out, _ = g.run_action(ident, IdentifyObject.Goal(zone="zone_1", num_glances=2), timeout=120)
    assert out.success, out.message
    assert list(out.class_names) == ["obj0", "obj1", "obj2", "obj3"] == list(meta["objects"])
    assert out.x[0] == pytest.approx(float(pose[0, 0]))
    assert out.phi[0] == pytest.approx(float(pose[0, 1]) * PHI_LIMIT)


def test_a_cancelled_training_keeps_its_state_and_bad_goals_are_refused(agent,
                                                                        tmp_path: Path) -> None:
    g = agent
    data = make_synthetic(tmp_path / "syn.h5")
    train = g.action_client(TrainHam, "train_ham", timeout=30)
    feedback: list = []
    handle = g.send_goal(train, TrainHam.Goal(dataset=str(data), glances=1, steps=100000),
                         feedback=lambda m: feedback.append(m.feedback))
    g.spin_until(lambda: len(feedback) >= 2, 60, "training feedback")
    g.spin_until(handle.cancel_goal_async().done, 10, "the cancel answer")
    res, status = g.result(handle, 60)
    assert status == GoalStatus.STATUS_CANCELED and not res.success
    assert "cancelled at step" in res.message and "ham_g01.resume" in res.message
    assert (tmp_path / "trained" / "ham_g01.resume").is_file()
    assert not (tmp_path / "trained" / "ham_g01.pt").exists()
    for goal, why in ((TrainHam.Goal(dataset=str(data), glances=0), "glances must be in 1..10"),
                      (TrainHam.Goal(dataset=str(data), glances=11), "glances must be in 1..10"),
                      (TrainHam.Goal(dataset=str(tmp_path / "none.h5"), glances=1), "none.h5"),
                      (TrainHam.Goal(dataset=str(data), config=str(tmp_path / "no.yaml"),
                                     glances=1), "no.yaml")):
        res, status = g.run_action(train, goal, timeout=60)
        assert not res.success and why in res.message, res.message
        assert status == GoalStatus.STATUS_ABORTED
