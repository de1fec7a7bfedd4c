"""Every file a node or CLI reads, corrupted, gets a clear error naming
the file and the problem: a CLI exits non-zero with the message, a node exits with it (or, for
a model the agent loads per goal, the goal's result says it).

- node parameter files (malformed YAML, an unknown key, a value of the wrong type, a section
  without `ros__parameters`), given to real node processes: each exits 2 naming the file;
- graph files (haptic_launch);
- the dataset HDF5 (truncated, flipped bytes, a wrong checksum, wrong shapes and dtypes, a
  header that claims huge arrays, bad metadata) and the dataset config;
- HAM checkpoints (truncated, wrong keys, a pickle payload that must never run, non-tensor
  weights, a config that does not fit its weights, metadata that does not fit the model);
- bags (a truncated or foreign MCAP segment, a missing or malformed metadata.yaml);
- a zones file (given to robot_state_publisher).

hypothesis (seeded) picks truncation points and flipped bytes; HAPTIC_FULL_RELIABILITY=1
multiplies the example counts (HAPTIC_FUZZ_SCALE, 10).
"""

from __future__ import annotations

import io
import json
import math
import os
import pickle
import shutil
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from action_msgs.msg import GoalStatus
from ham_learning.checkpoint import CheckpointError, load_checkpoint
from ham_learning.paths import default_models_dir
from haptic_bringup.graph_harness import RosGraph
from haptic_bringup.graph_spec import share_dir
from haptic_bringup.processes import DomainLease, resolve_executable, spawn, stop
from haptic_common.parameters import ParameterFileError, check_declared
from haptic_common.zones import ZoneConfig
from haptic_dataset.dataset import DatasetError, DatasetSpec, load_dataset
from haptic_dataset.paths import default_dataset_path
from haptic_msgs.action import IdentifyObject
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

FULL = os.environ.get("HAPTIC_FULL_RELIABILITY") == "1"
SCALE = int(os.environ.get("HAPTIC_FUZZ_SCALE", "10")) if FULL else 1
DATASET = Path(default_dataset_path())
MODEL = default_models_dir() / "ham_g01.pt"


def fuzz(examples: int):
    return settings(max_examples=examples * SCALE, deadline=None, derandomize=True,
                    database=None, phases=(Phase.explicit, Phase.generate),
                    suppress_health_check=list(HealthCheck))


# ------------------------------------------------------------------------------- node processes
@dataclass(frozen=True)
class NodeCase:
    """A node started with one corrupt file; it must exit 2 with all of `expect` in stderr."""

    package: str
    executable: str
    node: str
    files: dict[str, str]  # file name -> content ({tmp} is replaced by the directory)
    args: tuple[str, ...]  # ({tmp} is replaced)
    expect: tuple[str, ...]  # ({tmp} is replaced)


def _params(node: str, body: str) -> str:
    return f"{node}:\n  ros__parameters:\n{body}"


NODE_CASES = {
    "malformed params YAML (run_node)": NodeCase(
        "haptic_drivers", "ft_adapter", "ft_adapter",
        {"p.yaml": _params("ft_adapter", "    sign: [1\n")},
        ("--params-file", "{tmp}/p.yaml"),
        ("params file {tmp}/p.yaml", "not valid YAML", "line 3")),
    "unknown parameter (run_node)": NodeCase(
        "haptic_drivers", "ft_adapter", "ft_adapter",
        {"p.yaml": _params("ft_adapter", "    cutof_hz: 5.0\n")},
        ("--params-file", "{tmp}/p.yaml"),
        ("params file {tmp}/p.yaml", "unknown parameter(s) ['cutof_hz']", "cutoff_hz")),
    "parameter of the wrong type (run_node)": NodeCase(
        "haptic_drivers", "ft_adapter", "ft_adapter",
        {"p.yaml": _params("ft_adapter", "    sign: minus\n")},
        ("--params-file", "{tmp}/p.yaml"),
        ("'sign'", "expecting type 'INTEGER'", "params files: {tmp}/p.yaml")),
    "an int for a float (sim_node)": NodeCase(
        "haptic_sim", "sim_node", "haptic_sim",
        {"p.yaml": _params("haptic_sim", "    state_rate: 125\n")},
        ("--params-file", "{tmp}/p.yaml"),
        ("'state_rate'", "expecting type 'DOUBLE'", "params files: {tmp}/p.yaml")),
    "unknown parameter (glance_node: spin_with_helper)": NodeCase(
        "haptic_glance_controller", "glance_node", "glance_controller",
        {"p.yaml": _params("glance_controller", "    max_forse: 5.0\n")},
        ("--params-file", "{tmp}/p.yaml"),
        ("glance_controller: error: params file {tmp}/p.yaml", "['max_forse']")),
    "truncated dataset (mock_driver)": NodeCase(
        "haptic_drivers", "mock_driver", "mock_driver",
        {"p.yaml": _params("mock_driver", "    dataset_file: {tmp}/d.h5\n")},
        ("--params-file", "{tmp}/p.yaml"),
        ("mock_driver: error: {tmp}/d.h5", "truncated")),
    "malformed zones file (robot_state_publisher)": NodeCase(
        "haptic_viz", "robot_state_publisher", "robot_state_publisher",
        {"p.yaml": _params("robot_state_publisher", "    zones_file: {tmp}/z.yaml\n"),
         "z.yaml": "zones: {zone_1: [oops\n"},
        ("--params-file", "{tmp}/p.yaml"),
        ("robot_state_publisher: error: {tmp}/z.yaml: bad zones file",)),
}


def _damaged_models(models: Path) -> dict[int, str]:
    """A models directory whose model for n glances is damaged in its own way: n -> what
    the error must say."""
    models.mkdir()
    files = {1: (MODEL.read_bytes()[:4000], "not a loadable checkpoint"),
             2: (_edited(lambda b: b["state_dict"].__setitem__(_first(b), 5)),
                 "not float tensors"),
             3: (_edited(lambda b: b["meta"].pop("objects")), "lacks 'objects'"),
             4: (_edited(lambda b: b["meta"].__setitem__("glances", 7)), "trained for 7")}
    for n, (data, _) in files.items():
        (models / f"ham_g{n:02d}.pt").write_bytes(data)
    return {n: why for n, (_, why) in files.items()}


@pytest.fixture(scope="module")
def node_runs(tmp_path_factory):
    """Every NODE_CASE started at once (they only start and exit), and beside them the agent
    on a directory of damaged models (test_the_agent_answers_...): (results, agent graph)."""
    tmp = tmp_path_factory.mktemp("agent")
    agent = RosGraph(tmp / "logs")
    lease = DomainLease()
    env = {**os.environ, "ROS_DOMAIN_ID": str(lease.domain_id),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    procs, results = {}, {}
    try:
        agent.damaged = _damaged_models(tmp / "models")
        agent.start("ham_agent", "ham_agent", "ham_agent_node",
                    params=[share_dir("ham_agent") / "config/ham_agent.yaml"],
                    parameters={"models_dir": str(tmp / "models")})
        for name, case in NODE_CASES.items():
            tmp = tmp_path_factory.mktemp("node_case")
            for fname, text in case.files.items():
                (tmp / fname).write_text(text.replace("{tmp}", str(tmp)))
            if case.executable == "mock_driver":
                data = DATASET.read_bytes()
                (tmp / "d.h5").write_bytes(data[: len(data) // 3])
            cmd = [str(resolve_executable(case.package, case.executable)), "--ros-args",
                   "-r", f"__node:={case.node}",
                   *(a.replace("{tmp}", str(tmp)) for a in case.args)]
            procs[name] = (spawn(cmd, env=env), tmp)
        deadline = time.monotonic() + 120
        for name, (proc, tmp) in procs.items():
            try:
                out, _ = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                out = "(still running after 120 s)"
            results[name] = (proc.returncode, out, tmp)
        yield results, agent
    finally:
        stop([p for p, _ in procs.values()], grace_s=2.0)
        lease.release()
        agent.close()


@pytest.mark.parametrize("name", list(NODE_CASES))
def test_a_node_given_a_bad_file_exits_naming_it(node_runs, name) -> None:
    rc, out, tmp = node_runs[0][name]
    assert rc == 2, f"{name}: exit {rc}\n{out[-3000:]}"
    assert "Traceback" not in out, out[-3000:]
    for want in NODE_CASES[name].expect:
        assert want.replace("{tmp}", str(tmp)) in out, f"{name}: no {want!r} in\n{out[-3000:]}"


def test_shared_and_namespaced_params_sections_are_checked_as_rcl_applies_them(tmp_path):
    """A wildcard section (`/**`, shared by all nodes) may hold what only some nodes declare;
    a section for this node, also under a namespace, may not."""
    import rclpy
    from rclpy.node import Node

    ctx, lease = rclpy.Context(), DomainLease()
    rclpy.init(context=ctx, domain_id=lease.domain_id)
    try:
        node = Node("ft_adapter", namespace="/robot1", context=ctx)
        node.declare_parameter("sign", 1)
        f = tmp_path / "p.yaml"
        argv = ["x", "--ros-args", "--params-file", str(f)]
        f.write_text("/**:\n  ros__parameters:\n    only_for_others: 1\n"
                     "robot1:\n  ft_adapter:\n    ros__parameters:\n      sign: -1\n"
                     "other_node:\n  ros__parameters:\n    x: 1\n")
        check_declared(node, argv)
        f.write_text("/robot1/ft_adapter:\n  ros__parameters:\n    sign: -1\n    sgin: 1\n")
        with pytest.raises(ParameterFileError, match=r"p\.yaml: unknown parameter\(s\) \['sgin'"):
            check_declared(node, argv)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        lease.release()


@pytest.mark.parametrize(("text", "why"), [
    ("ft_adapter:\n  sign: -1\n", "section 'ft_adapter/sign' needs a 'ros__parameters'"),
    ("ft_adapter:\n  ros__parameters: [1, 2]\n", "must be a mapping"),
    ("- ft_adapter\n", "expected a mapping of node names"),
    ("ft_adapter: {ros__parameters: {sign: [1}}\n", "not valid YAML"),
])
def test_a_malformed_params_file_is_refused_before_rcl_reads_it(tmp_path, text, why) -> None:
    from haptic_common.parameters import check_files

    f = tmp_path / "p.yaml"
    f.write_text(text)
    with pytest.raises(ParameterFileError, match=why) as err:
        check_files(["x", "--ros-args", "--params-file", str(f)])
    assert str(err.value).startswith(f"params file {f}: "), err.value
    with pytest.raises(ParameterFileError, match="cannot read"):
        check_files(["x", "--ros-args", "--params-file", str(tmp_path / "absent.yaml")])


# ------------------------------------------------------------------------------- graph files
GRAPHS = {
    "malformed YAML": ("nodes: [{name: a, cmd: [true]\n", "not valid YAML"),
    "unknown top-level key": ("nodes:\n  - {name: a, cmd: ['true']}\nparam: [x.yaml]\n",
                              "unknown key(s) ['param']"),
    "unknown node key": ("nodes:\n  - {name: a, cmd: ['true'], paramters: {x: 1}}\n",
                         "node 'a': unknown key(s) ['paramters']"),
    "nodes not a list": ("nodes: {name: a}\n", "non-empty 'nodes' list"),
    "params not a list": ("nodes:\n  - {name: a, cmd: ['true'], params: x.yaml}\n",
                          "must be a list of strings"),
    "package not a string": ("nodes:\n  - {name: a, package: 7, executable: b}\n",
                             "'package' must be a string"),
    "parameters not a mapping": ("nodes:\n  - {name: a, cmd: ['true'], parameters: [1]}\n",
                                 "'parameters' must be a mapping"),
    "not a mapping": ("- a\n- b\n", "non-empty 'nodes' list"),
}


@pytest.mark.parametrize("case", list(GRAPHS))
def test_a_bad_graph_file_is_refused_naming_it(tmp_path, capsys, case) -> None:
    from haptic_bringup.launcher import main as launch

    path = tmp_path / "g.yaml"
    path.write_text(GRAPHS[case][0])
    assert launch([str(path), "--print"]) == 2
    err = capsys.readouterr().err
    assert f"haptic_launch: error: {path}" in err and GRAPHS[case][1] in err, err


# ------------------------------------------------------------------------------- dataset
def _rewrite(path: Path, edit) -> None:
    with h5py.File(path, "r+") as h:
        edit(h)


def _replace(name: str, make):
    def edit(h) -> None:
        data = make(h[name][()]) if name in h else None
        del h[name]
        if isinstance(data, tuple):  # (shape, dtype): declared, never written
            h.create_dataset(name, shape=data[0], dtype=data[1], chunks=True,
                             compression="gzip")
        else:
            h.create_dataset(name, data=data)
    return edit


DATASET_EDITS = {
    "checksum": (lambda h: h.attrs.__setitem__("content_sha256", "0" * 64), "checksum"),
    "format": (lambda h: h.attrs.__setitem__("format", "something-else"), "not a"),
    "version": (lambda h: h.attrs.__setitem__("format_version", 7), "format version"),
    "metadata not JSON": (lambda h: h.attrs.__setitem__("metadata", "{oops"), "not JSON"),
    "metadata not an object": (lambda h: h.attrs.__setitem__("metadata", "5"),
                               "JSON object"),
    "metadata lacks a key": (lambda h: h.attrs.__setitem__("metadata", "{}"), "lacks"),
    "pressure shape": (_replace("pressure", lambda a: a[..., :8]), "pressure is float32"),
    "outcome dtype": (_replace("outcome", lambda a: a.astype(np.int64)), "outcome is int64"),
    "missing array": (lambda h: h.__delitem__("wrench"), "missing arrays ['wrench']"),
    "objects not strings": (_replace("objects", lambda a: np.arange(len(a))), "strings"),
    "duplicate objects": (_replace("objects", lambda a: np.array([a[0]] * len(a), dtype="S")),
                          "distinct"),
    "huge declared grid": (_replace("x", lambda a: ((10**7,), "f8")), "at most"),
    "huge declared pressure": (_replace("pressure", lambda a: ((*a.shape[:3], 16, 4096),
                                                             "f4")), "pressure is float32"),
    "non-finite values": (_replace("peak_force", lambda a: np.full_like(a, np.nan)),
                          "non-finite"),
    "pressure out of range": (_replace("pressure", lambda a: a * 0 + 2.0), "outside [0, 1]"),
}


@pytest.mark.parametrize("case", list(DATASET_EDITS))
def test_a_damaged_dataset_is_refused_naming_the_problem(tmp_path, case) -> None:
    path = tmp_path / "d.h5"
    shutil.copy(DATASET, path)
    edit, why = DATASET_EDITS[case]
    _rewrite(path, edit)
    with pytest.raises(DatasetError) as err:
        load_dataset(path)
    assert str(err.value).startswith(f"{path}: ") and why in str(err.value), str(err.value)


@fuzz(12)
@given(cut=st.floats(0.0, 0.999), flips=st.lists(st.tuples(st.floats(0.0, 0.999),
                                                              st.integers(1, 255)),
                                                    min_size=0, max_size=30))
def test_truncated_or_flipped_datasets_are_refused(tmp_path_factory, cut, flips) -> None:
    data = bytearray(DATASET.read_bytes())
    for where, xor in flips:  # flipped bytes anywhere, then maybe a cut
        data[int(where * len(data))] ^= xor
    if not flips or cut < 0.5:
        data = data[: int(cut * len(data))]
    path = tmp_path_factory.mktemp("ds") / "d.h5"
    path.write_bytes(bytes(data))
    try:
        load_dataset(path)
    except DatasetError as exc:
        assert str(exc).startswith(f"{path}: "), exc
    else:  # a flip in slack space may leave a valid file: then it must be the shipped data
        np.testing.assert_array_equal(load_dataset(path).pressure,
                                      load_dataset(DATASET).pressure)


def test_the_cli_names_a_damaged_dataset(tmp_path, capsys) -> None:
    from haptic_dataset.atlas import main as atlas

    path = tmp_path / "d.h5"
    path.write_bytes(DATASET.read_bytes()[:1000])
    assert atlas(["--dataset", str(path), "--out", str(tmp_path / "a.png")]) == 2
    err = capsys.readouterr().err
    assert f"dataset_atlas: error: {path}: unreadable dataset" in err, err


@pytest.mark.parametrize(("text", "why"), [
    ("dataset: {objects: [a, b], zone: zone_1, x: [oops\n", "bad dataset config"),
    ("- 1\n- 2\n", "expected a mapping"),
    ("dataset: {objects: [a], zone: zone_1, x: {min: -1, max: 1, count: 3},\n"
     "  phi_over_pi: {min: -0.5, max: 0.5, count: 3}}\n", "phi must lie"),
    ("dataset: {objects: [a], zone: zone_1}\n", "bad dataset config"),
])
def test_a_bad_dataset_config_is_refused_naming_it(tmp_path, capsys, text, why) -> None:
    from haptic_bringup.collect import main as collect

    path = tmp_path / "dataset.yaml"
    path.write_text(text)
    with pytest.raises(DatasetError, match=why) as err:
        DatasetSpec.load(path)
    assert str(err.value).startswith(f"{path}: "), err.value
    assert collect(["--config", str(path), "--out", str(tmp_path / "o.h5")]) == 2
    assert f"collect_dataset: error: {path}: " in capsys.readouterr().err


# ------------------------------------------------------------------------------- checkpoints
class _Payload:
    """Unpickling this runs code: it must never happen."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def _blob() -> dict:
    return torch.load(MODEL, map_location="cpu", weights_only=True)


def _saved(blob) -> bytes:
    buf = io.BytesIO()
    torch.save(blob, buf)
    return buf.getvalue()


def _edited(edit) -> bytes:
    blob = _blob()
    edit(blob)
    return _saved(blob)


def _first(blob) -> str:
    return next(iter(blob["state_dict"]))


CHECKPOINTS = {
    "truncated": (lambda: MODEL.read_bytes()[:5000], "not a loadable checkpoint"),
    "empty": (lambda: b"", "not a loadable checkpoint"),
    "garbage": (lambda: os.urandom(3000), "not a loadable checkpoint"),
    "wrong keys": (lambda: _saved({"weights": torch.zeros(3)}), "not a ham-checkpoint"),
    "no state_dict": (lambda: _edited(lambda b: b.pop("state_dict")), "'state_dict' missing"),
    "non-tensor weight": (lambda: _edited(lambda b: b["state_dict"].__setitem__(_first(b), 5)),
                          "not float tensors"),
    "integer weight": (lambda: _edited(lambda b: b["state_dict"].__setitem__(
        _first(b), torch.zeros(2, dtype=torch.int64))), "not float tensors"),
    "unknown config key": (lambda: _edited(lambda b: b["model"].__setitem__("bogus", 1)),
                           "not a valid HAM config"),
    "config of a huge model": (lambda: _edited(lambda b: b["model"].__setitem__(
        "core_hidden", 100_000)), "do not fit"),
    "missing weight": (lambda: _edited(lambda b: b["state_dict"].pop(_first(b))),
                       "do not fit"),
    "NaN weight": (lambda: _edited(lambda b: b["state_dict"][_first(b)].fill_(math.nan)),
                   "non-finite"),
    "objects do not fit the classes": (lambda: _edited(lambda b: b["meta"].__setitem__(
        "objects", ["cuboid"])), "'objects' must be 4 distinct names"),
    "glances not a count": (lambda: _edited(lambda b: b["meta"].__setitem__("glances", -1)),
                            "'glances' must be a count"),
}


@pytest.mark.parametrize("case", list(CHECKPOINTS))
def test_a_damaged_checkpoint_is_refused_naming_the_problem(tmp_path, case) -> None:
    make, why = CHECKPOINTS[case]
    path = tmp_path / "m.pt"
    path.write_bytes(make())
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(path)
    assert str(err.value).startswith(f"{path}: ") and why in str(err.value), str(err.value)


@pytest.mark.filterwarnings("ignore:Detected pickle protocol:UserWarning")
def test_a_pickle_payload_in_a_checkpoint_never_runs(tmp_path) -> None:
    marker = tmp_path / "code_ran"
    for i, blob in enumerate([_Payload(marker), {"format": "ham-checkpoint", "x": _Payload(marker)},
                              {**_blob(), "meta": {"objects": _Payload(marker)}}]):
        path = tmp_path / f"p{i}.pt"
        path.write_bytes(pickle.dumps(blob) if i < 2 else _pickled_torch(blob))
        with pytest.raises(CheckpointError, match="not a loadable checkpoint"):
            load_checkpoint(path)
    assert not marker.exists()


def _pickled_torch(blob) -> bytes:
    buf = io.BytesIO()
    torch.save(blob, buf)  # torch.save pickles the payload object: loading must refuse it
    return buf.getvalue()


@fuzz(10)
@given(cut=st.floats(0.0, 0.999))
def test_a_checkpoint_cut_anywhere_is_refused(tmp_path_factory, cut) -> None:
    data = MODEL.read_bytes()
    path = tmp_path_factory.mktemp("ck") / "m.pt"
    path.write_bytes(data[: int(cut * len(data))])
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(path)
    assert str(err.value).startswith(f"{path}: "), err.value


def test_the_cli_names_a_damaged_checkpoint(tmp_path, capsys) -> None:
    from ham_learning.evaluate import main_eval

    models = tmp_path / "models"
    models.mkdir()
    (models / "ham_g01.pt").write_bytes(MODEL.read_bytes()[:4000])
    assert main_eval(["--models", str(models), "--batches", "1"]) == 2
    err = capsys.readouterr().err
    assert f"ham_eval: error: {models / 'ham_g01.pt'}: not a loadable checkpoint" in err, err


def test_the_agent_answers_a_goal_on_a_damaged_model_naming_it(node_runs) -> None:
    """Each goal loads the model of its glance count; a damaged one ends the goal aborted,
    the file and the problem in the message (no glance is tried: no glance controller runs)."""
    g = node_runs[1]
    models = Path(g.log_dir).parent / "models"
    ident = g.action_client(IdentifyObject, "identify_object", timeout=90)
    for n, why in g.damaged.items():
        res, status = g.run_action(ident, IdentifyObject.Goal(zone="zone_1", num_glances=n))
        assert status == GoalStatus.STATUS_ABORTED and not res.success, res.message
        assert res.message.startswith(f"{models / f'ham_g{n:02d}.pt'}: ") and why in res.message, \
            res.message
    assert g.procs["ham_agent"].poll() is None


# ------------------------------------------------------------------------------- bags
def _bag(path: Path, n: int = 6) -> Path:
    from haptic_bag.bag_writer import SegmentedBagWriter, TopicSpec
    from haptic_common.interfaces import message_definition
    from haptic_common.qos import to_bag_qos
    from rclpy.qos import QoSProfile
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    text, rihs = message_definition("std_msgs/msg/String")
    w = SegmentedBagWriter(path, segment_s=1.0)
    w.add_topic(TopicSpec("/chat", "std_msgs/msg/String", text, rihs,
                          (to_bag_qos(QoSProfile(depth=10)),)))
    for i in range(n):
        w.write("/chat", (100 + i // 3) * 10**9 + i, bytes(store.serialize_cdr(
            store.types["std_msgs/msg/String"](data=f"m{i}" * 50), "std_msgs/msg/String")))
    w.close()
    return path


def _bag_clis(path: Path, out: Path) -> dict[str, int]:
    from haptic_bag.export import main as export
    from haptic_bag.info import main as info
    from haptic_bag.play_node import main as play

    return {"bag_info": info([str(path)]), "bag_export": export([str(path), "--out", str(out)]),
            "bag_play": play(["bag_play", str(path), "--delay", "0"])}


def _segment(bag: Path) -> Path:
    return sorted(bag.glob("*.mcap"))[0]


BAGS = {
    "truncated segment": (lambda b: _segment(b).write_bytes(_segment(b).read_bytes()[:300]),
                          "_0.mcap is truncated"),
    "empty segment": (lambda b: _segment(b).write_bytes(b""), "_0.mcap is empty"),
    "foreign segment": (lambda b: _segment(b).write_bytes(b"PK\x03\x04" + bytes(500)),
                        "_0.mcap is not an MCAP file"),
    "missing metadata": (lambda b: (b / "metadata.yaml").unlink(), "no metadata.yaml"),
    "malformed metadata": (lambda b: (b / "metadata.yaml").write_text("a: [oops\n"),
                           "metadata.yaml"),
    "metadata not a mapping": (lambda b: (b / "metadata.yaml").write_text("- 1\n"),
                               "metadata"),
    "segment listed but gone": (lambda b: _segment(b).unlink(), "_0.mcap is missing"),
}


@pytest.mark.parametrize("case", list(BAGS))
def test_a_damaged_bag_is_refused_by_every_bag_cli_naming_it(tmp_path, capsys, case) -> None:
    bag = _bag(tmp_path / "b")
    edit, why = BAGS[case]
    edit(bag)
    codes = _bag_clis(bag, tmp_path / "out")
    err = capsys.readouterr().err
    assert codes == {"bag_info": 2, "bag_export": 2, "bag_play": 2}, (codes, err)
    for cli in codes:
        assert f"{cli}: error: {bag}" in err, err
    assert err.count(why) >= 3, err
    assert "Traceback" not in err


@fuzz(8)
@given(cut=st.floats(0.01, 0.999))
def test_a_bag_segment_cut_anywhere_is_refused_naming_it(tmp_path_factory, cut) -> None:
    from haptic_bag.bag_reader import BagError, summarize

    bag = _bag(tmp_path_factory.mktemp("bag") / "b")
    seg = _segment(bag)
    data = seg.read_bytes()
    seg.write_bytes(data[: max(1, int(cut * len(data)))])
    with pytest.raises(BagError) as err:
        summarize(bag)
    assert str(err.value).startswith(f"{bag}: ") and f"{seg.name} is" in str(err.value), \
        err.value


def test_a_bare_truncated_mcap_is_refused_naming_it(tmp_path, capsys) -> None:
    bag = _bag(tmp_path / "b")
    bare = tmp_path / "bare.mcap"
    bare.write_bytes(_segment(bag).read_bytes()[:700])
    codes = _bag_clis(bare, tmp_path / "out")
    err = capsys.readouterr().err
    assert set(codes.values()) == {2} and err.count("bare.mcap is truncated") >= 3, err


# ------------------------------------------------------------------------------- zones
@pytest.mark.parametrize(("text", "why"), [
    ("zones: {zone_1: [oops\n", "bad zones file"),
    ("- 1\n", "expected a mapping"),
    ("table_top_height: 0.75\nzones: {z: {origin: [0, 0], yaw: 0, half_width: -1}}\n",
     "half_width > 0"),
    ("table_top_height: 0.75\nzones: {}\n", "at least one zone"),
])
def test_a_bad_zones_file_is_refused_naming_it(tmp_path, text, why) -> None:
    path = tmp_path / "zones.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=why) as err:
        ZoneConfig.load(path)
    assert str(err.value).startswith(f"{path}: "), err.value
    with pytest.raises(ValueError, match="bad zones file"):
        ZoneConfig.load(tmp_path / "absent.yaml")


def test_metadata_of_the_shipped_files_is_what_the_loaders_accept() -> None:
    """The corruptions above start from good files: the shipped dataset and model load."""
    assert load_dataset(DATASET).size > 0
    assert json.loads(json.dumps(load_checkpoint(MODEL)[1]["objects"]))
