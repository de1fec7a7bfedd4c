"""The paper's online evaluation. The protocol and its tables as plain data, the
simulator's sensor-noise option, and `ham_online_eval --quick` through the real graph (sim +
controllers + glance controller + ham_agent as processes), resumed and refused."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from ham_agent.online_eval import (
    Answer,
    EvalError,
    Jitter,
    csv_row,
    plan,
    read_csv,
    summarize,
    table,
    write_csv,
)
from haptic_bringup.processes import resolve_executable
from haptic_sim.noise import SensorNoise
from haptic_sim.simulator import HapticSimulator
from haptic_sim.world import WorldConfig

OBJECTS = ("cuboid", "prism", "half_cylinder", "house")


def test_the_plan_is_the_papers_protocol_with_seeded_jitter() -> None:
    j = Jitter.parse("0.01,0.02,5")
    assert j == Jitter(0.01, 0.02, math.radians(5)) and j.on
    ps = plan(OBJECTS, [1, 8], trials=4, presentations=20, zone="zone_2", jitter=j, seed=3)
    assert len(ps) == 2 * 4 * 20 * 4 and [p.index for p in ps] == list(range(len(ps)))
    assert [p.obj for p in ps[:5]] == [*OBJECTS, "cuboid"]  # interleaved
    for g in (1, 8):
        for t in range(4):
            mine = [p for p in ps if p.glances == g and p.trial == t]
            assert {o: sum(p.obj == o for p in mine) for o in OBJECTS} == dict.fromkeys(
                OBJECTS, 20)
    assert all(abs(p.dx) <= 0.01 and abs(p.dy) <= 0.02 and abs(p.dyaw) <= math.radians(5)
               for p in ps)
    assert np.std([p.dx for p in ps]) > 0.004  # spread over the range, not a constant
    assert plan(OBJECTS, [1, 8], 4, 20, "zone_2", j, seed=3) == ps  # seeded
    assert plan(OBJECTS, [1, 8], 4, 20, "zone_2", j, seed=4) != ps
    assert all(p.dx == p.dy == p.dyaw == 0.0 for p in plan(OBJECTS, [2], 1, 2, "zone_1"))


@pytest.mark.parametrize("kwargs, why", [
    ({"glances": [0]}, "glance counts"), ({"glances": [1, 1]}, "glance counts"),
    ({"glances": [11]}, "glance counts"), ({"trials": 0}, "trials"),
    ({"presentations": 0}, "presentations"), ({"confidence": 1.5}, "confidence"),
    ({"confidence": float("nan")}, "confidence"),
])
def test_bad_plans_are_refused(kwargs: dict, why: str) -> None:
    args = {"objects": OBJECTS, "glances": [1], "trials": 1, "presentations": 1,
            "zone": "zone_1", **kwargs}
    with pytest.raises(EvalError, match=why):
        plan(**args)


@pytest.mark.parametrize("text", ["0.01,0.01", "a,b,c", "-0.01,0,0", "0.2,0,0", "0,0,inf"])
def test_bad_jitter_is_refused(text: str) -> None:
    with pytest.raises(EvalError):
        Jitter.parse(text)


def test_summary_is_the_mean_and_spread_over_trials(tmp_path: Path) -> None:
    ps = plan(OBJECTS[:2], [1, 3], trials=2, presentations=2, zone="zone_1")
    rows = []
    for p in ps:  # 1 glance: trial 0 all right, trial 1 half right; 3 glances: all right
        right = p.glances == 3 or p.trial == 0 or p.repeat == 0
        label = p.obj if right else "house"
        rows.append(csv_row(p, Answer(p.index, label, 0.9, p.glances, [0] * p.glances, 1.5,
                                      True)))
    s = summarize(rows)
    assert [r["glances"] for r in s] == [1, 3]
    assert s[0]["accuracy"] == pytest.approx(0.75) and s[0]["accuracy_std"] == pytest.approx(0.25)
    assert s[1]["accuracy"] == 1.0 and s[1]["accuracy_std"] == 0.0 and s[1]["trials"] == 2
    assert s[1]["mean_glances_used"] == 3.0 and s[0]["failed"] == 0
    assert "| 1 | 75.0 +- 25.0 % | > 80 % |" in table(s)
    write_csv(tmp_path / "r.csv", rows)  # and back, as a resumed run reads it
    assert summarize(read_csv(tmp_path / "r.csv")) == s


def test_sensor_noise_dead_taxels_and_gains_are_the_sensors_own() -> None:
    with pytest.raises(ValueError, match="unknown keys"):
        SensorNoise.from_dict({"tactile_sd": 0.1})
    for bad in ({"tactile_std": -1.0}, {"dead_taxels": 2.5}, {"gain_std": 0.9},
                {"force_std": float("nan")}):
        with pytest.raises(ValueError):
            SensorNoise.from_dict(bad)
    cfg = WorldConfig.load()
    cfg.raw["noise"] = {"dead_taxels": 20, "gain_std": 0.1}
    sims = [HapticSimulator(cfg, seed=s) for s in (5, 5, 6)]
    gains = [s._taxel_gain for s in sims]
    assert (gains[0] == 0).sum() == 20 and np.array_equal(gains[0], gains[1])
    assert not np.array_equal(gains[0], gains[2])  # another sensor
    live = gains[0][gains[0] > 0]
    assert 0.05 < np.std(live) < 0.15 and abs(np.mean(live) - 1.0) < 0.03
    sim = sims[0]  # the pad pressed flat on the bare table: what the taxels get, and read
    sim.place_object(None, "zone_1")
    _pressed(sim)
    raw, img = sim.tactile.image(sim.data.sensordata), sim.tactile_image()
    dead = gains[0] == 0
    assert raw.max() > 0.1 and (raw[dead] > 0).any() and (img[dead] == 0).all()
    np.testing.assert_allclose(img, np.clip(raw * gains[0], 0, 1), atol=1e-6)


def _pressed(sim: HapticSimulator) -> np.ndarray:
    """Press the level pad onto the table with the plain loop; the image at the event."""
    from haptic_description.kinematics import Kinematics
    from haptic_glance_controller.glance_machine import GlanceMachine
    from haptic_glance_controller.impedance_control import CartesianImpedanceController
    from haptic_glance_controller.plain_loop import run_glance

    r = run_glance(sim, CartesianImpedanceController(Kinematics.from_description()),
                   GlanceMachine(None, sim.config.zones), "zone_1", 0.0, 0.0, until_event=True)
    return r.image


def _run(*args: str, timeout: float = 400) -> subprocess.CompletedProcess:
    cmd = [str(resolve_executable("haptic_bringup", "ham_online_eval")), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                          start_new_session=True)


def test_quick_online_evaluation_through_the_graph_resumes_and_refuses(tmp_path: Path) -> None:
    out = tmp_path / "eval"
    r = _run("--out", str(out), "--quick", "--workers", "1")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    rows = read_csv(out / "results.csv")
    assert len(rows) == 8 and {row["obj"] for row in rows} == set(OBJECTS)
    assert all(row["success"] == "True" for row in rows), rows
    assert all(int(row["glances_used"]) == int(row["glances"]) for row in rows)
    summary = json.loads((out / "summary.json").read_text())["summary"]
    by_g = {s["glances"]: s for s in summary}
    assert by_g[2]["accuracy"] >= 0.75, rows  # the shipped 2-glance model, live
    assert (out / "accuracy.png").read_bytes()[:4] == b"\x89PNG"
    assert "| 2 |" in (out / "table.md").read_text()
    graph = (out / "graph.yaml").read_text()
    assert "ham_agent" in graph and "lockstep: true" in graph
    # the same command again: everything is answered, nothing runs twice
    lines = (out / "answers.jsonl").read_text()
    r = _run("--out", str(out), "--quick", "--workers", "1", timeout=60)
    assert r.returncode == 0 and "8 already in" in r.stdout, r.stdout + r.stderr
    assert (out / "answers.jsonl").read_text() == lines
    # other options into the same directory would mix runs
    r = _run("--out", str(out), "--quick", "--seed", "1", timeout=60)
    assert r.returncode == 2 and "other options" in r.stderr


@pytest.mark.parametrize("args, why", [
    (["--zone", "zone_9"], "unknown zone"), (["--jitter", "1,1"], "--jitter"),
    (["--trials", "0"], "trials"), (["--glances", "0-3"], "glance counts"),
    (["--noise", "0.1,-2,0"], "dead_taxels"), (["--policy", "best"], "--policy"),
    (["--models", "/nonexistent"], "no ham_gNN.pt"),
])
def test_bad_options_exit_2_and_start_nothing(tmp_path: Path, args: list[str], why: str) -> None:
    r = _run("--out", str(tmp_path / "e"), *args, timeout=60)
    assert r.returncode == 2 and why in r.stderr, r.stderr
    assert not (tmp_path / "e" / "graph.yaml").exists()
