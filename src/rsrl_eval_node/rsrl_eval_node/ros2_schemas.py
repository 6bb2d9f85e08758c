"""ros2msg schema text for MCAP channels, built from .msg files (no rclpy).

An MCAP ``ros2msg`` schema is the message's own .msg text followed by the text of every message
type it depends on (transitively, each once, depth-first in order of first use), each introduced
the way rosbag2 (rosbag2_cpp's LocalMessageDefinitionSource) writes it::

    <definition of pkg/msg/Type>
    ================================================================================
    MSG: std_msgs/Header
    <definition>
    ================================================================================
    MSG: builtin_interfaces/Time
    <definition>

Comments are kept, as rosbag2 keeps them; mcap_ros2's parser (the vendored rosidl_adapter) and
rosbag2 both ignore them.

.msg files are looked up in a search path. Each entry may be

* an install prefix (``<prefix>/share/<pkg>/msg/<Type>.msg``; the venv is one, and so is a
  colcon ``install/<pkg>`` or merged ``install`` dir),
* a ``share`` directory (``<share>/<pkg>/msg/<Type>.msg``),
* a package source directory (``<dir>/msg/<Type>.msg`` where ``<dir>/package.xml`` names the
  package, e.g. this repo's ``msgs/`` for rsrl_msgs).

The default path is: ``$RSRL_MSG_PATH`` (os.pathsep-separated), this repo's ``msgs/``, every
prefix of ``$AMENT_PREFIX_PATH``, then ``sys.prefix``.
"""
from __future__ import annotations

import os
import re
import sys
from functools import lru_cache
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence, Tuple, Union

SEPARATOR = "=" * 80

PRIMITIVE_TYPES = frozenset(
    {
        "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
        "int32", "uint32", "int64", "uint64", "string", "wstring",
    }
)

# The schema names (pkg/msg/Type) of everything an rsrl bag records.
RSRL_PACKAGE = "rsrl_msgs"
ENV_STEP = "rsrl_msgs/msg/EnvStep"
ACTION = "rsrl_msgs/msg/Action"
EPISODE_SUMMARY = "rsrl_msgs/msg/EpisodeSummary"
RISK_REPORT = "rsrl_msgs/msg/RiskReport"
RISK_ROW = "rsrl_msgs/msg/RiskRow"
AGENT_METRICS = "rsrl_msgs/msg/AgentMetrics"
JOINT_STATE = "sensor_msgs/msg/JointState"
RECORDED_TYPES = (ENV_STEP, ACTION, EPISODE_SUMMARY, RISK_REPORT, AGENT_METRICS, JOINT_STATE)

_REPO_MSGS = Path(__file__).resolve().parents[3] / "msgs"

PathLike = Union[str, os.PathLike]


class SchemaNotFoundError(LookupError):
    """A .msg file needed for a schema is not on the search path."""


def default_search_path() -> List[Path]:
    """$RSRL_MSG_PATH, the repo's msgs/, $AMENT_PREFIX_PATH prefixes, sys.prefix."""
    out: List[Path] = []
    for var in ("RSRL_MSG_PATH",):
        out += [Path(p) for p in os.environ.get(var, "").split(os.pathsep) if p]
    out.append(_REPO_MSGS)
    out += [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    out.append(Path(sys.prefix))
    seen, unique = set(), []
    for p in out:
        if p not in seen:
            seen.add(p)
            unique.append(p)
    return unique


def split_type_name(name: str) -> Tuple[str, str]:
    """'pkg/msg/Type' or 'pkg/Type' -> ('pkg', 'Type')."""
    parts = name.strip().split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f"not a message type name (want pkg/msg/Type or pkg/Type): {name!r}")


def _package_xml_name(directory: Path) -> Optional[str]:
    try:
        text = (directory / "package.xml").read_text(encoding="utf-8")
    except OSError:
        return None
    m = re.search(r"<name>\s*([^<\s]+)\s*</name>", text)
    return m.group(1) if m else None


def find_msg_file(pkg: str, type_name: str, search_path: Optional[Sequence[PathLike]] = None) -> Path:
    """Path of ``<pkg>/msg/<type_name>.msg`` on the search path (see the module docstring)."""
    entries = [Path(p) for p in (search_path if search_path is not None else default_search_path())]
    tried: List[str] = []
    for entry in entries:
        candidates = [entry / "share" / pkg / "msg", entry / pkg / "msg"]
        if entry.name == pkg or _package_xml_name(entry) == pkg:
            candidates.append(entry / "msg")
        for d in candidates:
            f = d / f"{type_name}.msg"
            tried.append(str(f))
            if f.is_file():
                return f
    raise SchemaNotFoundError(
        f"no definition of {pkg}/msg/{type_name} on the search path; looked for "
        + ", ".join(tried)
        + ". Pass search_path=[...] (an install prefix, a share dir or a package source dir) "
        "or set RSRL_MSG_PATH."
    )


def _field_dependencies(pkg: str, text: str) -> List[Tuple[str, str]]:
    """(pkg, Type) of every non-primitive field type in a .msg text, in order of appearance."""
    deps: List[Tuple[str, str]] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        ftype = line.split()[0]
        ftype = re.sub(r"\[.*?\]$", "", ftype)  # arrays: T[], T[3], T[<=3]
        ftype = re.sub(r"<=\d+$", "", ftype)  # bounded strings: string<=10
        if ftype in PRIMITIVE_TYPES:
            continue
        if "/" in ftype:
            dep = split_type_name(ftype)
        elif ftype == "Header":  # ROS 1 habit, still accepted by rosidl for std_msgs/Header
            dep = ("std_msgs", "Header")
        else:
            dep = (pkg, ftype)
        if dep not in deps:
            deps.append(dep)
    return deps


def _read_definition(pkg: str, type_name: str, search_path: Optional[Sequence[PathLike]]) -> str:
    return find_msg_file(pkg, type_name, search_path).read_text(encoding="utf-8").strip("\n")


def build_schema_text(type_name: str, search_path: Optional[Sequence[PathLike]] = None) -> str:
    """The full ros2msg schema text of ``type_name`` ('pkg/msg/Type' or 'pkg/Type')."""
    key = tuple(str(p) for p in search_path) if search_path is not None else None
    return _build_schema_text_cached(type_name, key)


@lru_cache(maxsize=64)
def _build_schema_text_cached(type_name: str, search_key: Optional[Tuple[str, ...]]) -> str:
    search_path = list(search_key) if search_key is not None else None
    pkg, name = split_type_name(type_name)
    root = _read_definition(pkg, name, search_path)
    order: List[Tuple[str, str]] = []
    texts: Dict[Tuple[str, str], str] = {}

    def visit(dpkg: str, dname: str, text: str) -> None:
        for dep in _field_dependencies(dpkg, text):
            if dep == (pkg, name) or dep in texts:
                continue
            texts[dep] = _read_definition(dep[0], dep[1], search_path)
            order.append(dep)
            visit(dep[0], dep[1], texts[dep])

    visit(pkg, name, root)
    parts = [root]
    for dpkg, dname in order:
        parts.append(f"{SEPARATOR}\nMSG: {dpkg}/{dname}\n{texts[(dpkg, dname)]}")
    return "\n".join(parts) + "\n"


def all_schemas(
    search_path: Optional[Sequence[PathLike]] = None, types: Iterable[str] = RECORDED_TYPES
) -> Dict[str, str]:
    """{schema name: schema text} for every type an rsrl bag records."""
    return {t: build_schema_text(t, search_path) for t in types}
