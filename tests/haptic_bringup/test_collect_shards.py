"""collect_dataset on K machines: `--shard I/N` partitions the grid's rows, `--merge` assembles
the parts directories of all machines into the dataset a single run writes, and refuses
incomplete, conflicting or differently made parts. Parts are written directly (the format's
own save_row) except in the last test, which records a shard through the graph."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest
from haptic_bringup import collect
from haptic_bringup.processes import resolve_executable
from haptic_bringup.provenance import VERSION
from haptic_dataset.dataset import STORED, DatasetSpec, load_dataset, part_path, save_row
from haptic_dataset.synthetic import synthetic_row

CONFIG = """\
dataset:
  zone: zone_1
  objects: [cuboid, prism, house]
  x: {min: -0.5, max: 0.5, count: 5}
  phi_over_pi: {min: -0.1, max: 0.1, count: 3}
"""
PROV = {"collector": VERSION, "git_commit": "0123abcd", "mujoco": "9.9.9",
        "numpy": "2.0.0", "python": "3.11.0",
        "source_sha256": {"haptic_sim/config/world.yaml": "aaaa", "haptic_sim/config/sim.yaml":
                          "bbbb"}}
SIM = {"operator_placed": False, "driver": "haptic_sim", "timestep": 0.001, "lockstep": True}


@pytest.fixture
def cfg(tmp_path: Path, monkeypatch) -> Path:
    """The small grid's YAML; provenance() fixed (no git/versions race) and no robot stack
    may start in these tests."""
    path = tmp_path / "small.yaml"
    path.write_text(CONFIG)
    monkeypatch.setattr(collect, "provenance", lambda: json.loads(json.dumps(PROV)))

    def no_worker(*_a, **_k):
        raise AssertionError("a robot stack was started")

    monkeypatch.setattr(collect, "Worker", no_worker)
    return path


def _row(spec: DatasetSpec, obj: int, ix: int):
    return synthetic_row(spec, obj, ix, np.random.default_rng(100 * obj + ix))


def _parts(spec: DatasetSpec, parts: Path, rows, shard=None, sim_description="/a/lwr.xml"):
    """A parts directory as collect_dataset leaves it (manifest, sim_info, part files)."""
    collect._check_manifest(parts, spec, shard, json.loads(json.dumps(PROV)))
    (parts / "sim_info.json").write_text(json.dumps({**SIM, "description": sim_description}))
    for r in rows:
        save_row(parts, spec, _row(spec, *r))
    return parts


def _shards(spec: DatasetSpec, tmp_path: Path, n: int) -> list[Path]:
    return [_parts(spec, tmp_path / f"s{i}of{n}", collect.shard_rows(spec.rows(), i, n), (i, n),
                   sim_description=f"/machine{i}/lwr.xml") for i in range(1, n + 1)]


def _merge(tmp_path: Path, cfg: Path, *dirs: Path, out: str = "merged.h5") -> int:
    return collect.main(["--merge", *map(str, dirs), "--out", str(tmp_path / out),
                         "--config", str(cfg)])


def test_shards_partition_the_grid() -> None:
    for spec in (DatasetSpec.load(), DatasetSpec.from_config({"dataset": {
            "zone": "zone_1", "objects": ["a", "b"], "x": {"min": -1, "max": 1, "count": 3},
            "phi_over_pi": {"min": 0, "max": 0.1, "count": 2}}})):
        rows = spec.rows()
        for n in sorted({1, 2, 3, 4, 5, 7, 16, len(rows)}):
            if n > len(rows):
                continue
            shards = [collect.shard_rows(rows, i, n) for i in range(1, n + 1)]
            flat = [r for s in shards for r in s]
            assert sorted(flat) == sorted(rows) and len(flat) == len(rows), n  # exactly once
            assert max(map(len, shards)) - min(map(len, shards)) <= 1, n
            assert shards == [collect.shard_rows(rows, i, n) for i in range(1, n + 1)]
    # the paper's grid on 3 machines: every machine records rows of every object
    full = DatasetSpec.load().rows()
    assert all({o for o, _ in collect.shard_rows(full, i, 3)} == {0, 1, 2, 3} for i in (1, 2, 3))
    assert collect.parse_shard("2/3") == (2, 3) and collect.parse_shard("1/1") == (1, 1)


@pytest.mark.parametrize("value", ["0/3", "4/3", "3", "1/0", "0/0", "-1/3", "a/b", "1/3/5",
                                   " 1/3", "1/3 ", "1.0/3", "", "1/", "/3", "16/16", "1/16"])
def test_bad_shard_values_are_refused_before_anything_starts(value, cfg, tmp_path, capsys
                                                             ) -> None:
    before = set(tmp_path.iterdir())
    code = collect.main(["--out", str(tmp_path / "x.h5"), "--config", str(cfg), f"--shard={value}",
                         "--workers", "1"])
    err = capsys.readouterr().err
    assert code == 2 and "collect_dataset: error: --shard" in err, err
    assert ("I/N" in err or "1 <= I <= N" in err or "at most 15 machines" in err), err
    assert set(tmp_path.iterdir()) == before  # no parts directory, no manifest


def test_merge_of_shards_is_the_single_machine_dataset(cfg, tmp_path, capsys) -> None:
    spec = DatasetSpec.load(cfg)
    single = _parts(spec, tmp_path / "single.h5.parts", spec.rows())
    assert collect.main(["--out", str(tmp_path / "single.h5"), "--config", str(cfg),
                         "--workers", "1"]) == 0
    one = load_dataset(tmp_path / "single.h5", expect=spec)
    assert single.is_dir()

    for n in (2, 3):
        dirs = _shards(spec, tmp_path / f"n{n}", n)
        assert _merge(tmp_path, cfg, *dirs[::-1], out=f"merged{n}.h5") == 0  # any order
        merged = load_dataset(tmp_path / f"merged{n}.h5", expect=spec)
        for k in ("x", "phi", *STORED):
            assert np.array_equal(getattr(merged, k), getattr(one, k)), k
        assert merged.objects == one.objects
        with h5py.File(tmp_path / "single.h5") as a, h5py.File(tmp_path / f"merged{n}.h5") as b:
            assert a.attrs["content_sha256"] == b.attrs["content_sha256"]
        assert set(one.metadata) <= set(merged.metadata)
        for k in (*PROV, "entries", "outcome_counts", "grid", "objects", "recorded_through"):
            assert merged.metadata[k] == one.metadata[k], k
        assert merged.metadata["simulator"]["lockstep"] is True
        shards = sorted(m["shard"] for m in merged.metadata["merged_from"])
        assert shards == [f"{i}/{n}" for i in range(1, n + 1)]
        assert sum(m["rows"] for m in merged.metadata["merged_from"]) == 15
    assert "merged 3 parts directories (15 rows)" in capsys.readouterr().out

    # a row recorded twice with identical data (a part copied along) is fine
    a, b = _shards(spec, tmp_path / "dup", 2)
    shutil.copy(part_path(a, 0, 0), part_path(b, 0, 0))
    assert _merge(tmp_path, cfg, a, b, out="dup.h5") == 0
    assert np.array_equal(load_dataset(tmp_path / "dup.h5").pressure, one.pressure)


def test_merge_refuses_a_missing_row(cfg, tmp_path, capsys) -> None:
    spec = DatasetSpec.load(cfg)
    a, b = _shards(spec, tmp_path, 2)
    part_path(b, 0, 1).unlink()  # shard 2/2's first row: (0, 1)
    assert _merge(tmp_path, cfg, a, b) == 1
    err = capsys.readouterr().err
    assert "1 of 15 rows are in none of the parts directories" in err, err
    assert "object 0 'cuboid', x index 1" in err and "shard 2/2" in err and "not finished" in err
    assert _merge(tmp_path, cfg, a) == 1
    err = capsys.readouterr().err
    assert "7 of 15 rows" in err and "shard 2/2, whose parts directory was not given" in err, err
    assert not (tmp_path / "merged.h5").exists()


def test_merge_refuses_parts_made_differently(cfg, tmp_path, capsys) -> None:
    spec = DatasetSpec.load(cfg)
    a, b = _shards(spec, tmp_path, 2)
    manifest = json.loads((b / "manifest.json").read_text())
    good = json.dumps(manifest)
    manifest["provenance"]["source_sha256"]["haptic_sim/config/world.yaml"] = "cccc"
    (b / "manifest.json").write_text(json.dumps(manifest))
    assert _merge(tmp_path, cfg, a, b) == 1
    err = capsys.readouterr().err
    assert f"{b} was recorded with other code/config/versions than {a}" in err, err
    assert "haptic_sim/config/world.yaml: aaaa != cccc" in err, err

    manifest = json.loads(good)
    manifest["provenance"]["mujoco"] = "9.9.8"
    (b / "manifest.json").write_text(json.dumps(manifest))
    assert _merge(tmp_path, cfg, a, b) == 1
    assert "mujoco: 9.9.9 != 9.9.8" in capsys.readouterr().err

    (b / "manifest.json").write_text(good)
    sim = (b / "sim_info.json").read_text()
    (b / "sim_info.json").write_text(json.dumps({**json.loads(sim), "lockstep": False}))
    assert _merge(tmp_path, cfg, a, b) == 1
    err = capsys.readouterr().err
    assert "sim_info.json differs" in err and "lockstep: True != False" in err, err
    (b / "sim_info.json").write_text(sim)

    # the same row recorded twice with different data: both files named
    save_row(b, spec, synthetic_row(spec, 0, 0, np.random.default_rng(7)))
    assert _merge(tmp_path, cfg, a, b) == 1
    err = capsys.readouterr().err
    assert "recorded twice with different data" in err, err
    assert str(part_path(a, 0, 0)) in err and str(part_path(b, 0, 0)) in err
    part_path(b, 0, 0).unlink()
    assert _merge(tmp_path, cfg, a, b) == 0  # and once repaired it merges

    # another grid, a directory that is no parts directory, the same one twice
    other = tmp_path / "other.yaml"
    other.write_text(CONFIG.replace("count: 3", "count: 4"))
    c = _parts(DatasetSpec.load(other), tmp_path / "c", [(0, 0)])
    assert _merge(tmp_path, cfg, a, b, c) == 1
    assert f"{c} holds rows of another grid" in capsys.readouterr().err
    assert _merge(tmp_path, cfg, a, tmp_path) == 2
    assert "not a collect_dataset parts directory" in capsys.readouterr().err
    assert _merge(tmp_path, cfg, a, b, a) == 2
    assert "is given twice" in capsys.readouterr().err
    assert collect.main(["--merge", str(a), "--shard", "1/2", "--out", "x.h5"]) == 2
    assert "--merge takes no --shard" in capsys.readouterr().err


def test_resume_refuses_another_shard_or_provenance(cfg, tmp_path, capsys, monkeypatch) -> None:
    spec = DatasetSpec.load(cfg)
    out = tmp_path / "x.h5"
    parts = _parts(spec, collect.default_parts(out, (1, 2)), [(0, 0)], (1, 2))
    assert parts.name == "x.h5.shard1of2.parts"
    args = ["--out", str(out), "--config", str(cfg), "--parts", str(parts)]
    assert collect.main([*args, "--shard", "2/2"]) == 2
    assert "was started for shard 1/2, not shard 2/2" in capsys.readouterr().err
    assert collect.main(args) == 2
    assert "was started for shard 1/2, not the whole grid" in capsys.readouterr().err
    monkeypatch.setattr(collect, "provenance", lambda: {**PROV, "git_commit": "fedc"})
    assert collect.main([*args, "--shard", "1/2"]) == 2
    assert "git_commit: 0123abcd != fedc" in capsys.readouterr().err


def test_a_shard_through_the_graph_then_merged(tmp_path: Path) -> None:
    """Machine 2 of 2 records its one row through the graph, writes no HDF5, and a rerun
    finds it done; merged with machine 1's parts (same provenance) it gives the dataset."""
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(CONFIG.replace("[cuboid, prism, house]", "[cuboid]")
                   .replace("count: 5", "count: 2").replace("count: 3", "count: 2"))
    spec = DatasetSpec.load(cfg)
    out = tmp_path / "tiny.h5"
    exe = str(resolve_executable("haptic_bringup", "collect_dataset"))
    cmd = [exe, "--out", str(out), "--config", str(cfg), "--shard", "2/2", "--workers", "1"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stdout + run.stderr
    parts = tmp_path / "tiny.h5.shard2of2.parts"
    assert "shard 2/2 complete, 1 rows" in run.stdout and "--merge" in run.stdout, run.stdout
    assert sorted(p.name for p in parts.glob("o*_x*.npz")) == ["o0_x001.npz"]
    assert not out.exists()
    manifest = json.loads((parts / "manifest.json").read_text())
    assert manifest["shard"] == "2/2" and manifest["last_run"]["glances"] == 2
    assert manifest["provenance"]["source_sha256"]
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and "1/1 rows on disk" in again.stdout, again.stdout
    assert "this run 0 glances" in again.stdout

    # machine 1's parts, made with the same provenance and simulator
    first = tmp_path / "m1"
    collect._check_manifest(first, spec, (1, 2), manifest["provenance"])
    shutil.copy(parts / "sim_info.json", first / "sim_info.json")
    save_row(first, spec, _row(spec, 0, 0))
    merged = subprocess.run([exe, "--merge", str(first), str(parts), "--out", str(out),
                             "--config", str(cfg)], capture_output=True, text=True, timeout=120)
    assert merged.returncode == 0, merged.stdout + merged.stderr
    ds = load_dataset(out, expect=spec)
    assert ds.size == 4 and ds.metadata["simulator"]["lockstep"] is True
    assert ds.metadata["git_commit"] == manifest["provenance"]["git_commit"]
    assert (ds.outcome[0, 1] < 8).all() and (ds.sim_time[0, 1] > 0).all()
