"""The cached haptic-glance dataset: grid, on-disk format, atomic part files and the one loader.

File format (HDF5, `format = "haptic-glance-dataset"`, `format_version = 1`); O objects, X
locations, P orientations, entries indexed [object, ix, iphi] in the paper's recording order
(x outer, phi inner):

    x            (X,)          float64  normalised zone coordinate, ascending
    phi          (P,)          float64  sensor tilt [rad], ascending
    objects      (O,)          str      class names; the label of objects[i] is i
    pressure     (O,X,P,16,16) float32  normalised pressure [0, 1] at the tactile event, row =
                                        pad y (taxel row), col = pad x; all zero unless SUCCESS
    outcome      (O,X,P)       uint8    haptic_msgs/ExecuteGlance outcome code (0 = SUCCESS)
    wrench       (O,X,P,6)     float32  F/T force [N] and torque [N m] at the event, sensor frame
    sensor_pose  (O,X,P,7)     float64  tool pose at the event, world frame: x y z qw qx qy qz
    peak_force   (O,X,P)       float32  max contact force during the glance [N]
    sim_time     (O,X,P)       float64  sim time at the end of the glance [s]
    attrs: metadata (JSON: how the data was made), content_sha256 (of x, phi, pressure, outcome)

Failed glances (HIGH_FORCE, DEVIATION, NO_CONTACT, TIMEOUT, STALLED, ERROR) are stored with their
outcome and an all-zero pressure image: what the tactile array reported (nothing over the
threshold). The learner sees exactly that, the pose plus an empty image (see haptic_dataset.lookup).

Recording writes one part file per (object, x) row of P glances, each written to a temporary
file and renamed into place, so a killed collector leaves only whole rows; the final file is
assembled the same way. A crash never leaves a file that loads as valid but is wrong.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from haptic_common.zones import PHI_LIMIT, X_LIMIT

FORMAT = "haptic-glance-dataset"
FORMAT_VERSION = 1
TAXELS = 16
SUCCESS = 0
OUTCOME_NAMES = ("SUCCESS", "HIGH_FORCE", "DEVIATION", "NO_CONTACT", "TIMEOUT", "INVALID",
                 "BUSY", "ERROR", "CANCELED", "STALLED")
STORED = ("pressure", "outcome", "wrench", "sensor_pose", "peak_force", "sim_time")


class DatasetError(ValueError):
    """A dataset or part file that is missing, corrupt or does not match what was asked for."""


@dataclass(frozen=True)
class DatasetSpec:
    """What to record: objects, zone and the (x, phi) grid. The label of objects[i] is i."""

    objects: tuple[str, ...]
    zone: str
    x: tuple[float, ...]
    phi: tuple[float, ...]
    seed: int = 0

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> DatasetSpec:
        d = cfg.get("dataset", cfg)
        try:
            xs, ps = d["x"], d["phi_over_pi"]
            x = np.linspace(float(xs["min"]), float(xs["max"]), int(xs["count"]))
            phi = np.linspace(float(ps["min"]), float(ps["max"]), int(ps["count"])) * math.pi
            spec = cls(tuple(str(o) for o in d["objects"]), str(d["zone"]),
                       tuple(float(v) for v in x), tuple(float(v) for v in phi),
                       int(d.get("seed", 0)))
        except (KeyError, TypeError, ValueError) as exc:
            raise DatasetError(f"bad dataset config: {exc!r}") from exc
        spec.check()
        return spec

    @classmethod
    def load(cls, path: str | os.PathLike | None = None) -> DatasetSpec:
        """The spec in a YAML file (default: the installed haptic_dataset/config/dataset.yaml)."""
        path = Path(path) if path else default_config_path()
        try:
            cfg = yaml.safe_load(path.read_text())
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise DatasetError(f"{path}: bad dataset config: "
                               f"{' '.join(str(exc).split())}") from exc
        if not isinstance(cfg, Mapping):
            raise DatasetError(f"{path}: bad dataset config: expected a mapping, got "
                               f"{type(cfg).__name__}")
        try:
            return cls.from_config(cfg)
        except DatasetError as exc:
            raise DatasetError(f"{path}: {exc}") from exc

    def check(self) -> None:
        if not self.objects or len(set(self.objects)) != len(self.objects):
            raise DatasetError(f"objects must be distinct and non-empty, got {self.objects}")
        for name, v in (("x", self.x), ("phi", self.phi)):
            a = np.asarray(v)
            if a.size < 1 or not np.isfinite(a).all() or (np.diff(a) <= 0).any():
                raise DatasetError(f"grid {name} must be finite and ascending, got {v}")
        if max(abs(v) for v in self.x) > X_LIMIT:
            raise DatasetError(f"grid x must lie in [-1, 1], got {min(self.x)}..{max(self.x)}")
        if max(abs(p) for p in self.phi) > PHI_LIMIT + 1e-9:
            raise DatasetError("grid phi must lie in [-0.3 pi, 0.3 pi]")

    @property
    def shape(self) -> tuple[int, int, int]:
        return len(self.objects), len(self.x), len(self.phi)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def rows(self) -> list[tuple[int, int]]:
        """(object index, x index) of every part, in the paper's recording order."""
        return [(o, i) for o in range(len(self.objects)) for i in range(len(self.x))]

    def fingerprint(self) -> str:
        blob = json.dumps(asdict(self), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


def default_config_path() -> Path:
    from .paths import default_spec_path

    return default_spec_path()


# --------------------------------------------------------------------------- part files
@dataclass
class Row:
    """One recorded row: P glances of one object at one x (phi ascending)."""

    obj: int
    ix: int
    pressure: np.ndarray  # (P, 16, 16) float32
    outcome: np.ndarray  # (P,) uint8
    wrench: np.ndarray  # (P, 6) float32
    sensor_pose: np.ndarray  # (P, 7) float64
    peak_force: np.ndarray  # (P,) float32
    sim_time: np.ndarray  # (P,) float64
    wall_time: float = 0.0  # s spent recording the row
    messages: list[str] = field(default_factory=list)

    @classmethod
    def empty(cls, obj: int, ix: int, n_phi: int) -> Row:
        return cls(obj, ix, np.zeros((n_phi, TAXELS, TAXELS), np.float32),
                   np.full(n_phi, 255, np.uint8), np.zeros((n_phi, 6), np.float32),
                   np.zeros((n_phi, 7)), np.zeros(n_phi, np.float32), np.zeros(n_phi),
                   messages=[""] * n_phi)


def part_path(parts: Path, obj: int, ix: int) -> Path:
    return Path(parts) / f"o{obj}_x{ix:03d}.npz"


def _atomic_write(path: Path, write) -> None:
    """Write via a temporary file in the same directory, fsync, then rename into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would make a shipped file private
    try:
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_row(parts: Path, spec: DatasetSpec, row: Row) -> Path:
    if (row.outcome == 255).any():
        raise DatasetError(f"row o{row.obj} x{row.ix} is incomplete")
    path = part_path(parts, row.obj, row.ix)
    arrays = {k: getattr(row, k) for k in STORED}

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            np.savez(f, fingerprint=spec.fingerprint(), obj=row.obj, ix=row.ix,
                     wall_time=row.wall_time, messages=np.array(row.messages, dtype=str),
                     **arrays)

    _atomic_write(path, write)
    return path


def load_row(path: Path, spec: DatasetSpec) -> Row:
    """A part file, checked against the spec (a stale or damaged part raises DatasetError)."""
    n_phi = len(spec.phi)
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["fingerprint"]) != spec.fingerprint():
                raise DatasetError(f"{path}: recorded for another grid/object set")
            row = Row(int(z["obj"]), int(z["ix"]), *(z[k] for k in STORED),
                      wall_time=float(z["wall_time"]), messages=list(z["messages"]))
    except DatasetError:
        raise
    except Exception as exc:  # zipfile/np errors on a damaged file
        raise DatasetError(f"{path}: unreadable part file ({exc})") from exc
    _check_entries(str(path), row.pressure, row.outcome, row.wrench, row.sensor_pose,
                   row.peak_force, row.sim_time, (n_phi,))
    return row


# --------------------------------------------------------------------------- the dataset
@dataclass
class GlanceDataset:
    """The loaded, validated dataset (arrays as in the module docstring)."""

    x: np.ndarray
    phi: np.ndarray
    objects: tuple[str, ...]
    pressure: np.ndarray
    outcome: np.ndarray
    wrench: np.ndarray
    sensor_pose: np.ndarray
    peak_force: np.ndarray
    sim_time: np.ndarray
    metadata: dict[str, Any]

    @property
    def size(self) -> int:
        return int(self.outcome.size)

    def outcome_counts(self) -> dict[str, int]:
        return outcome_counts(self.outcome)


def outcome_counts(outcome: np.ndarray) -> dict[str, int]:
    vals, counts = np.unique(np.asarray(outcome), return_counts=True)
    return {(OUTCOME_NAMES[v] if v < len(OUTCOME_NAMES) else str(v)): int(c)
            for v, c in zip(vals.tolist(), counts.tolist(), strict=True)}


def _content_hash(x, phi, pressure, outcome) -> str:
    h = hashlib.sha256()
    for a in (x, phi, pressure, outcome):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def merge_parts(dirs: Sequence[Path], spec: DatasetSpec) -> dict[tuple[int, int], Path]:
    """The part file of each recorded row across several parts directories (the shards of one
    recording), for `assemble`. A row found in more than one directory must hold identical
    arrays in every one (the first is used); a differing duplicate, or a part file that is not
    a row of `spec`'s grid, raises DatasetError naming the files. Rows found in none are simply
    absent from the result (`assemble` refuses to write an incomplete grid)."""
    grid = {part_path(Path("."), *r).name: r for r in spec.rows()}
    found: dict[tuple[int, int], Path] = {}
    for d in map(Path, dirs):
        for path in sorted(d.glob("o*_x*.npz")):
            row = grid.get(path.name)
            if row is None:
                raise DatasetError(f"{path}: not a row of the grid {spec.shape}")
            if row not in found:
                found[row] = path
                continue
            a, b = load_row(found[row], spec), load_row(path, spec)
            same = (a.obj, a.ix) == (b.obj, b.ix) and all(
                np.array_equal(getattr(a, k), getattr(b, k)) for k in STORED)
            if not same:
                raise DatasetError(f"row object {row[0]} x index {row[1]} was recorded twice "
                                   f"with different data: {found[row]} and {path}; keep one "
                                   "of them")
    return found


def assemble(parts: Path | Mapping[tuple[int, int], Path], spec: DatasetSpec, out: Path,
             metadata: Mapping[str, Any]) -> Path:
    """Gather every part into one HDF5 file (atomically); raise if any row is missing.

    `parts` is a parts directory, or a map (object, x index) -> part file (`merge_parts`)."""
    import h5py

    o, nx, nphi = spec.shape
    files = dict(parts) if isinstance(parts, Mapping) else {
        r: part_path(parts, *r) for r in spec.rows()}
    missing = [p for p in spec.rows() if p not in files or not Path(files[p]).is_file()]
    if missing:
        raise DatasetError(f"{len(missing)} of {len(spec.rows())} rows not recorded yet "
                           f"(first: object {missing[0][0]}, x index {missing[0][1]})")
    arr = {
        "pressure": np.zeros((o, nx, nphi, TAXELS, TAXELS), np.float32),
        "outcome": np.zeros((o, nx, nphi), np.uint8),
        "wrench": np.zeros((o, nx, nphi, 6), np.float32),
        "sensor_pose": np.zeros((o, nx, nphi, 7)),
        "peak_force": np.zeros((o, nx, nphi), np.float32),
        "sim_time": np.zeros((o, nx, nphi)),
    }
    row_wall = 0.0
    for oi, ix in spec.rows():
        row = load_row(files[oi, ix], spec)
        if (row.obj, row.ix) != (oi, ix):
            raise DatasetError(f"part {files[oi, ix]} holds row {row.obj},{row.ix}")
        for k in STORED:
            arr[k][oi, ix] = getattr(row, k)
        row_wall += row.wall_time
    x, phi = np.array(spec.x), np.array(spec.phi)
    meta = {**metadata, "grid": {"x": list(spec.x), "phi": list(spec.phi)},
            "objects": list(spec.objects), "zone": spec.zone, "seed": spec.seed,
            "entries": spec.size, "outcome_counts": outcome_counts(arr["outcome"]),
            "row_wall_s_sum": round(row_wall, 1)}

    def write(tmp: str) -> None:
        with h5py.File(tmp, "w") as h:
            h.attrs["format"] = FORMAT
            h.attrs["format_version"] = FORMAT_VERSION
            h.attrs["metadata"] = json.dumps(meta, sort_keys=True)
            h.attrs["content_sha256"] = _content_hash(x, phi, arr["pressure"], arr["outcome"])
            h.create_dataset("x", data=x)
            h.create_dataset("phi", data=phi)
            h.create_dataset("objects", data=np.array(spec.objects, dtype=object),
                             dtype=h5py.string_dtype())
            for k, v in arr.items():
                h.create_dataset(k, data=v, compression="gzip", compression_opts=9,
                                 shuffle=True, chunks=(1, 1, *v.shape[2:]))

    _atomic_write(Path(out), write)
    return Path(out)


def load_dataset(path: str | os.PathLike, expect: DatasetSpec | None = None) -> GlanceDataset:
    """Load and validate a dataset file; DatasetError names what is wrong.

    Checks the format tag and version, every array's shape and dtype, the grid (ascending,
    finite; equal to `expect`'s if given, as are the objects), value ranges, that only
    SUCCESS entries carry pressure, the metadata and the content checksum.
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"no dataset at {path} (record one with collect_dataset)")
    try:
        with h5py.File(path, "r") as h:
            if h.attrs.get("format") != FORMAT:
                raise DatasetError(f"{path}: not a {FORMAT} file")
            if int(h.attrs.get("format_version", -1)) != FORMAT_VERSION:
                raise DatasetError(f"{path}: format version {h.attrs.get('format_version')} "
                                   f"!= {FORMAT_VERSION}")
            need = ("x", "phi", "objects", *STORED)
            absent = [k for k in need if k not in h]
            if absent:
                raise DatasetError(f"{path}: missing arrays {absent}")
            not_arrays = [k for k in need if not isinstance(h[k], h5py.Dataset)]
            if not_arrays:
                raise DatasetError(f"{path}: {not_arrays} must be arrays, not groups")
            # the grid first, then every stored array's declared shape and dtype: a damaged
            # or foreign file must not make the loader allocate what its header claims
            for k in ("x", "phi", "objects"):
                if h[k].ndim != 1 or h[k].shape[0] > MAX_GRID:
                    raise DatasetError(f"{path}: {k} must be 1-D with at most {MAX_GRID} "
                                       f"entries, got shape {list(h[k].shape)}")
            data = {k: h[k][()] for k in ("x", "phi", "objects")}
            shape = (len(data["objects"]), len(data["x"]), len(data["phi"]))
            _check_layout(str(path), {k: (h[k].shape, h[k].dtype) for k in STORED}, shape)
            data.update({k: h[k][()] for k in STORED})
            meta_txt, digest = h.attrs.get("metadata"), h.attrs.get("content_sha256")
    except DatasetError:
        raise
    except Exception as exc:  # OSError from a truncated / non-HDF5 file, KeyError, ...
        raise DatasetError(f"{path}: unreadable dataset ({exc})") from exc
    try:
        meta = json.loads(meta_txt)
    except (TypeError, ValueError) as exc:
        raise DatasetError(f"{path}: metadata is not JSON ({exc})") from exc
    if not isinstance(meta, dict):
        raise DatasetError(f"{path}: metadata must be a JSON object, got "
                           f"{type(meta).__name__}")
    if not all(isinstance(o, (bytes, str)) for o in data["objects"]):
        raise DatasetError(f"{path}: objects must be strings, got {data['objects'].dtype}")
    try:
        objects = tuple(o.decode() if isinstance(o, bytes) else o for o in data["objects"])
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{path}: object names are not UTF-8 ({exc})") from exc
    if not objects or len(set(objects)) != len(objects) or not all(objects):
        raise DatasetError(f"{path}: objects must be distinct, non-empty names, got "
                           f"{list(objects)}")
    x, phi = np.asarray(data["x"]), np.asarray(data["phi"])
    for name, a in (("x", x), ("phi", phi)):
        if a.ndim != 1 or a.dtype != np.float64 or not np.isfinite(a).all() \
                or (np.diff(a) <= 0).any():
            raise DatasetError(f"{path}: grid {name} must be finite ascending float64")
    shape = (len(objects), len(x), len(phi))
    _check_entries(str(path), *(data[k] for k in STORED), shape)
    if expect is not None:
        if objects != expect.objects:
            raise DatasetError(f"{path}: objects {objects} != expected {expect.objects}")
        for name, a, b in (("x", x, expect.x), ("phi", phi, expect.phi)):
            if len(a) != len(b) or not np.allclose(a, b, atol=1e-9):
                raise DatasetError(f"{path}: grid {name} differs from the expected grid")
    for key in ("created", "entries", "outcome_counts", "collector"):
        if key not in meta:
            raise DatasetError(f"{path}: metadata lacks '{key}'")
    if digest != _content_hash(x, phi, data["pressure"], data["outcome"]):
        raise DatasetError(f"{path}: content checksum mismatch (corrupt file)")
    return GlanceDataset(x, phi, objects, *(data[k] for k in STORED), metadata=meta)


MAX_GRID = 100_000  # entries of x, phi or objects a file may declare (the shipped: 41, 41, 4)
LAYOUT = {"pressure": (np.float32, (TAXELS, TAXELS)), "outcome": (np.uint8, ()),
          "wrench": (np.float32, (6,)), "sensor_pose": (np.float64, (7,)),
          "peak_force": (np.float32, ()), "sim_time": (np.float64, ())}


def _check_layout(where: str, arrays: Mapping[str, tuple[Sequence[int], Any]],
                  shape: Sequence[int]) -> None:
    """Each stored array's (shape, dtype) is the format's for a grid of `shape`."""
    for name, (dtype, tail) in LAYOUT.items():
        shp, dt = tuple(arrays[name][0]), np.dtype(arrays[name][1])
        want = (*tuple(shape), *tail)
        if shp != want or dt != dtype:
            raise DatasetError(f"{where}: {name} is {dt}{list(shp)}, "
                               f"expected {np.dtype(dtype)}{list(want)}")


def _check_entries(where: str, pressure, outcome, wrench, sensor_pose, peak_force, sim_time,
                   shape: Sequence[int]) -> None:
    arrays = {"pressure": pressure, "outcome": outcome, "wrench": wrench,
              "sensor_pose": sensor_pose, "peak_force": peak_force, "sim_time": sim_time}
    arrays = {k: np.asarray(a) for k, a in arrays.items()}
    _check_layout(where, {k: (a.shape, a.dtype) for k, a in arrays.items()}, shape)
    for name, a in arrays.items():
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise DatasetError(f"{where}: {name} has non-finite values")
    if (outcome >= len(OUTCOME_NAMES)).any():
        raise DatasetError(f"{where}: unknown outcome codes {np.unique(outcome).tolist()}")
    if pressure.size and (pressure.min() < 0.0 or pressure.max() > 1.0):
        raise DatasetError(f"{where}: pressure outside [0, 1]")
    failed = outcome != SUCCESS
    if failed.any() and np.abs(pressure[failed]).max() > 0.0:
        raise DatasetError(f"{where}: a failed glance carries a pressure image")
