"""The parameter files a node was started with, checked: a bad file is an error naming it.

rcl reads `--params-file` files itself, and what it does with a bad one is not what an
operator needs: malformed YAML fails `rclpy.init` with a C-level parse error, a value of the
wrong type fails the node's `declare_parameter` with a traceback that does not name the file,
and an unknown key (a typo: `lockstepp: true`) is ignored without a word, so the node silently
runs with the default. Here:

- `check_files(argv)` (before `rclpy.init`): every params file exists, is YAML, and is a
  mapping of node sections with a `ros__parameters` mapping each; ParameterFileError names the
  file and the problem (line and column for a YAML error).
- `check_declared(node, argv)` (after the node declared its parameters): every key of the
  sections for this node (its name or fully qualified name; wildcard sections such as `/**`
  are shared by many nodes and not checked) is a declared parameter; ParameterFileError names
  the file, the unknown keys and the known ones.
- `describe(exc, argv)`: an error from declaring a parameter (a wrong type), with the files
  the value may have come from.

`haptic_common.spinning.run_node` and `spin_with_helper` run these for every node of the repo;
a node exits 2 with the message.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

SECTION_KEY = "ros__parameters"


class ParameterFileError(ValueError):
    """A params file that is missing, malformed or names parameters its node does not have."""


def params_files(argv: Sequence[str] | None = None) -> list[Path]:
    """The `--params-file` paths in the `--ros-args` sections of `argv` (default sys.argv)."""
    argv = sys.argv if argv is None else argv
    out, in_ros, it = [], False, iter(argv)
    for tok in it:
        if tok == "--ros-args":
            in_ros = True
        elif tok == "--":
            in_ros = False
        elif in_ros and tok == "--params-file":
            path = next(it, None)
            if path is not None:
                out.append(Path(path))
    return out


def _load(path: Path) -> list[tuple[str, dict[str, Any]]]:
    """(node key, its parameters) of every section of a params file; namespaces may nest
    (`robot1: {haptic_sim: {ros__parameters: ...}}` is `robot1/haptic_sim`)."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterFileError(f"params file {path}: cannot read it ({exc})") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParameterFileError(f"params file {path}: not valid YAML: "
                                 f"{' '.join(str(exc).split())}") from exc
    if data is None:
        return []
    if not isinstance(data, dict):
        raise ParameterFileError(f"params file {path}: expected a mapping of node names to "
                                 f"sections, got {type(data).__name__}")
    out: list[tuple[str, dict[str, Any]]] = []

    def walk(section: Any, where: str) -> None:
        if not isinstance(section, dict) or not section:
            raise ParameterFileError(f"params file {path}: section {where!r} needs a "
                                     f"'{SECTION_KEY}' mapping")
        for key, value in section.items():
            if key == SECTION_KEY:
                if value is not None and not isinstance(value, dict):
                    raise ParameterFileError(f"params file {path}: '{where}: {SECTION_KEY}' "
                                             f"must be a mapping, got {value!r:.60}")
                out.append((where, value or {}))
            else:
                walk(value, f"{where}/{key}")

    for key, section in data.items():
        walk(section, str(key))
    return out


def check_files(argv: Sequence[str] | None = None) -> None:
    """ParameterFileError for the first params file of `argv` that is missing or malformed."""
    for path in params_files(argv):
        _load(path)


def _flatten(params: Mapping[str, Any], prefix: str = "") -> Iterator[str]:
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            yield from _flatten(value, f"{name}.")
        else:
            yield name


def _for_node(key: str, node) -> bool:
    """Whether a params-file section key names `node` itself (wildcards do not)."""
    if "*" in key:
        return False
    fqn = node.get_fully_qualified_name().lstrip("/")
    key = key.lstrip("/")
    return key == fqn or (node.get_namespace() == "/" and key == node.get_name())


def check_declared(node, argv: Sequence[str] | None = None) -> None:
    """ParameterFileError if a params file section for `node` sets a parameter the node does
    not declare (rcl would ignore it: the node would run on the default)."""
    declared = set(node.list_parameters([], 0).names)
    for path in params_files(argv):
        for key, params in _load(path):
            if not _for_node(key, node):
                continue
            unknown = sorted(set(_flatten(params)) - declared)
            if unknown:
                raise ParameterFileError(
                    f"params file {path}: unknown parameter(s) {unknown} for node "
                    f"'{node.get_name()}' (a typo? it would be ignored); known: "
                    f"{sorted(declared)}")


def describe(exc: BaseException, argv: Sequence[str] | None = None) -> str:
    """`exc` (e.g. rclpy's InvalidParameterTypeException) with the params files given."""
    files = params_files(argv)
    return f"{exc}" + (f" (params files: {', '.join(map(str, files))})" if files else "")
