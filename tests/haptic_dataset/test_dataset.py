"""The dataset format: part files, assembly and the validating loader (no ROS)."""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from haptic_dataset.dataset import (
    DatasetError,
    DatasetSpec,
    Row,
    assemble,
    load_dataset,
    load_row,
    part_path,
    save_row,
)
from haptic_dataset.synthetic import make_synthetic, synthetic_row, synthetic_spec


@pytest.fixture(scope="module")
def synth(tmp_path_factory) -> Path:
    return make_synthetic(tmp_path_factory.mktemp("ds") / "synthetic.h5")


def test_installed_spec_is_the_papers_grid() -> None:
    spec = DatasetSpec.load()
    assert spec.shape == (4, 41, 41) and spec.size == 6724
    assert spec.x[0] == -1.0 and spec.x[-1] == 1.0
    assert np.diff(spec.x) == pytest.approx(0.05)
    assert spec.phi[0] == pytest.approx(-0.3 * math.pi) and spec.phi[-1] == pytest.approx(
        0.3 * math.pi)
    assert spec.objects == ("cuboid", "prism", "half_cylinder", "house")
    # the paper's order: x outer, phi inner -> rows are (object, x)
    assert spec.rows()[:2] == [(0, 0), (0, 1)] and spec.rows()[41] == (1, 0)


def test_synthetic_round_trip(synth: Path) -> None:
    spec = synthetic_spec()
    ds = load_dataset(synth, expect=spec)
    assert ds.pressure.shape == (4, 9, 9, 16, 16) and ds.pressure.dtype == np.float32
    assert ds.objects == spec.objects and ds.size == 324
    assert ds.outcome_counts() == {"SUCCESS": 324 - 2 * 9, "HIGH_FORCE": 2 * 9}
    assert ds.metadata["entries"] == 324 and ds.metadata["grid"]["x"] == list(spec.x)
    failed = ds.outcome != 0
    assert (ds.pressure[failed] == 0).all() and (ds.pressure[~failed].max(axis=(1, 2)) > 0.5).all()


def test_expected_grid_or_objects_mismatch_is_an_error(synth: Path) -> None:
    with pytest.raises(DatasetError, match="grid x"):
        load_dataset(synth, expect=synthetic_spec(nx=11))
    with pytest.raises(DatasetError, match="objects"):
        load_dataset(synth, expect=synthetic_spec(objects=3))


def _copy_and(synth: Path, tmp_path: Path, edit) -> Path:
    out = tmp_path / "edited.h5"
    out.write_bytes(synth.read_bytes())
    with h5py.File(out, "r+") as h:
        edit(h)
    return out


@pytest.mark.parametrize(("edit", "match"), [
    (lambda h: h.attrs.__setitem__("format", "other"), "not a haptic-glance-dataset"),
    (lambda h: h.attrs.__setitem__("format_version", 99), "format version"),
    (lambda h: h.__delitem__("wrench"), "missing arrays"),
    (lambda h: h.attrs.__setitem__("metadata", "{not json"), "not JSON"),
    (lambda h: h.attrs.__setitem__("metadata", "{}"), "metadata lacks"),
    (lambda h: h["outcome"].__setitem__((0, 0, 0), 42), "unknown outcome"),
    (lambda h: h["pressure"].__setitem__((1, 1, 1, 0, 0), np.nan), "non-finite"),
    (lambda h: h["pressure"].__setitem__((1, 1, 1, 0, 0), 1.5), "outside"),
    (lambda h: h["pressure"].__setitem__((1, 1, 1, 0, 0), 0.123), "checksum"),
    (lambda h: h["pressure"].__setitem__((0, 0, 0, 0, 0), 0.5), "failed glance"),
])
def test_a_damaged_dataset_gets_a_clear_error(synth: Path, tmp_path: Path, edit, match) -> None:
    with pytest.raises(DatasetError, match=match):
        load_dataset(_copy_and(synth, tmp_path, edit))


def test_truncated_or_missing_files_get_a_clear_error(synth: Path, tmp_path: Path) -> None:
    cut = tmp_path / "cut.h5"
    cut.write_bytes(synth.read_bytes()[: synth.stat().st_size // 2])
    with pytest.raises(DatasetError, match="unreadable"):
        load_dataset(cut)
    with pytest.raises(DatasetError, match="no dataset"):
        load_dataset(tmp_path / "absent.h5")


def test_parts_are_atomic_checked_and_complete_before_assembly(tmp_path: Path) -> None:
    spec = synthetic_spec(objects=2, nx=2, nphi=3)
    rng = np.random.default_rng(1)
    save_row(tmp_path, spec, synthetic_row(spec, 0, 0, rng))
    assert [p.name for p in tmp_path.iterdir()] == ["o0_x000.npz"]  # no temporary left over
    with pytest.raises(DatasetError, match="3 of 4 rows not recorded"):
        assemble(tmp_path, spec, tmp_path / "out.h5", {"created": "x", "collector": "x"})
    assert not (tmp_path / "out.h5").exists()
    with pytest.raises(DatasetError, match="incomplete"):
        save_row(tmp_path, spec, Row.empty(0, 1, 3))
    part = part_path(tmp_path, 0, 0)
    part.write_bytes(part.read_bytes()[:100])
    with pytest.raises(DatasetError, match="unreadable part"):
        load_row(part, spec)
    save_row(tmp_path, spec, synthetic_row(spec, 0, 0, rng))
    with pytest.raises(DatasetError, match="another grid"):
        load_row(part, synthetic_spec(objects=2, nx=3, nphi=3))


def test_bad_dataset_configs_are_rejected() -> None:
    base = {"zone": "zone_1", "objects": ["a", "b"], "x": {"min": -1, "max": 1, "count": 3},
            "phi_over_pi": {"min": -0.3, "max": 0.3, "count": 3}}
    assert DatasetSpec.from_config(base).shape == (2, 3, 3)
    for bad, match in ((dict(base, objects=["a", "a"]), "distinct"),
                       (dict(base, x={"min": -2, "max": 1, "count": 3}), r"\[-1, 1\]"),
                       (dict(base, phi_over_pi={"min": -0.5, "max": 0.3, "count": 3}), "phi"),
                       ({k: v for k, v in base.items() if k != "x"}, "bad dataset config")):
        with pytest.raises(DatasetError, match=match):
            DatasetSpec.from_config(bad)


def test_atlas_renders_every_object(synth: Path, tmp_path: Path) -> None:
    from haptic_dataset.atlas import main

    out = tmp_path / "atlas.png"
    assert main(["--dataset", str(synth), "--out", str(out), "--every", "4"]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG" and out.stat().st_size > 10_000
    assert main(["--dataset", str(tmp_path / "none.h5"), "--out", str(out)]) == 2


def test_the_force_map_names_every_glance_over_the_bound(synth: Path, tmp_path: Path) -> None:
    import dataclasses

    from haptic_dataset.force_map import force_figures, main, render_forces

    ds = load_dataset(synth)
    peak = np.full_like(ds.peak_force, 3.0)
    peak[1, 2, 3], peak[0, 0, 0] = 25.0, 18.5
    peak[2, 1, 1] = 18.0  # at the bound: not over it
    figs = force_figures(dataclasses.replace(ds, peak_force=peak), stop=15.0, bound=1.2)
    assert figs.glances == peak.size and figs.bound == pytest.approx(18.0)
    assert [(name, x, outcome, p) for name, x, _, outcome, p in figs.over] == [
        (ds.objects[1], float(ds.x[2]), figs.over[0][3], 25.0),
        (ds.objects[0], float(ds.x[0]), figs.over[1][3], 18.5)]
    assert figs.over[0][2] == pytest.approx(ds.phi[3] / math.pi)
    assert figs.worst == 25.0 and figs.line().startswith(f"2 of {peak.size} glances above 18 N")
    out = tmp_path / "forces.png"
    render_forces(dataclasses.replace(ds, peak_force=peak), out)
    assert out.read_bytes()[:4] == b"\x89PNG" and out.stat().st_size > 10_000
    assert main(["--dataset", str(tmp_path / "none.h5"), "--out", str(out)]) == 2
