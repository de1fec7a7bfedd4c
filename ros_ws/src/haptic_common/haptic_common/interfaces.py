"""Message definitions and type hashes of every interface the graph uses, without rosidl.

Bags and the live bridge must carry each topic's full message definition (so Foxglove, the
`mcap` tools and `ros2 bag` decode our custom types without our packages) and its RIHS01 type
hash. The store is `rosbags`' ROS 2 Jazzy typestore plus the workspace's own interface packages
(`haptic_msgs`, and `tf2_msgs` where it is built here), parsed from their installed `.msg` and
`.action` files; the hashes rosidl generated (`share/<pkg>/<kind>/<Name>.json`) are the truth and
`check_hashes` proves the parsed definitions reproduce them.
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Iterable
from functools import lru_cache
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

# Interface packages of this workspace whose types are not (or not all) in rosbags' store.
WORKSPACE_INTERFACES = ("haptic_msgs", "tf2_msgs")
_ACTION_SECTIONS = ("Goal", "Result", "Feedback")


class UnknownType(KeyError):
    """A message type neither rosbags' Jazzy store nor a workspace package defines."""


def _action_types(pkg: str, name: str, text: str, kind: str = "action") -> dict[str, str]:
    """The message texts of an `.action` file's topic-carried types (Goal, Result, Feedback
    and FeedbackMessage, the one on `<action>/_action/feedback`), named `pkg/<kind>/...`."""
    sections = _split_sections(text)
    if len(sections) != 3:
        raise ValueError(f"{pkg}/action/{name}.action: expected 3 sections, got {len(sections)}")
    types = {f"{pkg}/{kind}/{name}_{sec}": body
             for sec, body in zip(_ACTION_SECTIONS, sections, strict=True)}
    types[f"{pkg}/{kind}/{name}_FeedbackMessage"] = (
        f"unique_identifier_msgs/UUID goal_id\n{pkg}/{kind}/{name}_Feedback feedback\n"
    )
    return types


def _split_sections(text: str) -> list[str]:
    parts, current = [], []
    for line in text.splitlines():
        if line.strip() == "---":
            parts.append("\n".join(current) + "\n")
            current = []
        else:
            current.append(line)
    parts.append("\n".join(current) + "\n")
    return parts


def _package_types(pkg: str, share: Path) -> dict[str, str]:
    types: dict[str, str] = {}
    for path in sorted((share / "msg").glob("*.msg")):
        types[f"{pkg}/msg/{path.stem}"] = path.read_text()
    for path in sorted((share / "action").glob("*.action")):
        types.update(_action_types(pkg, path.stem, path.read_text()))
    return types


def share_dir(pkg: str) -> Path | None:
    """The installed share directory of `pkg`, or None when it is not installed."""
    try:
        return Path(get_package_share_directory(pkg))
    except PackageNotFoundError:
        return None


def _action_alias(msgtype: str) -> str:
    pkg, _, name = msgtype.split("/")
    return f"{pkg}/msg/{name}"


@lru_cache(maxsize=1)
def _definition_store() -> Typestore:
    """The store with every action type also under `pkg/msg/Name`: rosbags (and the `ros2msg`
    schema format, read by Foxglove and mcap-ros2) name nested types `pkg/Name`, which an
    action type's own name cannot express."""
    store = typestore()
    aliases: dict[str, str] = {}
    for pkg in WORKSPACE_INTERFACES:
        share = share_dir(pkg)
        for path in sorted((share / "action").glob("*.action")) if share else ():
            aliases.update(_action_types(pkg, path.stem, path.read_text(), kind="msg"))
    alias_store = get_typestore(Stores.ROS2_JAZZY)
    alias_store.register({k: v for k, v in store.fielddefs.items()
                          if k not in alias_store.fielddefs})
    for name, text in aliases.items():
        if name not in alias_store.fielddefs:
            alias_store.register(get_types_from_msg(text, name))
    return alias_store


@lru_cache(maxsize=1)
def _action_type_names() -> frozenset[str]:
    return frozenset(k for k in typestore().fielddefs if "/action/" in k)


def _unalias(text: str) -> str:
    """Give the aliased action types their real names again: `MSG: pkg/action/Name` headers,
    and same-package relative references (`Name field`) in field lines, which both rosbags
    (relative to the owner: `pkg/action/`) and the ROS msg parser of mcap-ros2 and Foxglove
    (relative to the package) resolve; a three-part name in a field line is not valid msg."""
    lines = []
    for line in text.splitlines(keepends=True):
        head, _, rest = line.partition(" ")
        if head == "MSG:":
            pkg, _, name = rest.strip().partition("/")
            if f"{pkg}/action/{name}" in _action_type_names():
                line = f"MSG: {pkg}/action/{name}\n"
        else:
            base = head.split("[")[0]
            pkg, _, name = base.partition("/")
            if name and f"{pkg}/action/{name}" in _action_type_names():
                line = line.replace(base, name, 1)
        lines.append(line)
    return "".join(lines)


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """rosbags' Jazzy store extended with the installed workspace interfaces (cached)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    for pkg in WORKSPACE_INTERFACES:
        share = share_dir(pkg)
        if share is None:
            continue
        fresh = {k: v for k, v in _package_types(pkg, share).items() if k not in store.fielddefs}
        for name, text in fresh.items():
            store.register(get_types_from_msg(text, name))
    return store


def message_definition(msgtype: str) -> tuple[str, str]:
    """(concatenated ros2msg definition with every nested type, RIHS01 hash) of `msgtype`."""
    store = typestore()
    if msgtype not in store.fielddefs:
        raise UnknownType(
            f"unknown message type {msgtype!r}: not in ROS 2 Jazzy's standard interfaces nor in "
            f"the workspace packages {', '.join(WORKSPACE_INTERFACES)}")
    if "/action/" not in msgtype:
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
        return text, store.hash_rihs01(msgtype)
    text, _ = _definition_store().generate_msgdef(_action_alias(msgtype), ros_version=2)
    return _unalias(text), store.hash_rihs01(msgtype)


def message_class(msgtype: str) -> type:
    """The generated Python class of `msgtype` (`pkg/msg/Name`, or an action's topic type
    `pkg/action/Name_FeedbackMessage`); rclpy needs it for type support even for raw bytes."""
    try:
        pkg, kind, name = msgtype.split("/")
        module = importlib.import_module(f"{pkg}.{kind}")
        if kind == "action" and "_" in name:
            action, _, part = name.rpartition("_")
            return getattr(getattr(module, action).Impl, part)
        return getattr(module, name)
    except (ValueError, ImportError, AttributeError) as exc:
        raise UnknownType(f"no Python message class for {msgtype!r}: {exc}") from None


def generated_hashes(pkg: str) -> dict[str, str]:
    """The RIHS01 hashes rosidl wrote for `pkg`'s interfaces (`share/<pkg>/*/*.json`)."""
    share = share_dir(pkg)
    hashes: dict[str, str] = {}
    if share is None:
        return hashes
    for path in share.glob("*/*.json"):
        for entry in json.loads(path.read_text()).get("type_hashes", []):
            hashes[entry["type_name"]] = entry["hash_string"]
    return hashes


def check_hashes(packages: Iterable[str] = WORKSPACE_INTERFACES) -> dict[str, tuple[str, str]]:
    """Types whose parsed definition hashes differently from rosidl's: {type: (ours, rosidl)}."""
    store = typestore()
    wrong = {}
    for pkg in packages:
        for name, expected in generated_hashes(pkg).items():
            ours = store.hash_rihs01(name) if name in store.fielddefs else expected
            if name.startswith(f"{pkg}/") and ours != expected:
                wrong[name] = (ours, expected)
    return wrong
