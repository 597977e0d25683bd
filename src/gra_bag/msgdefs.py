"""Message definitions and type hashes of ROS 2 message types, from the installed packages.

rosbag2 stores in each MCAP schema the full ``ros2msg`` definition of a type, its own ``.msg``
text followed by the text of every type it uses, and in each channel the type's RIHS01 hash.
Both are read here from ``<share>/<pkg>/msg/<Type>.msg`` and ``.json`` under
``$AMENT_PREFIX_PATH`` and ``sys.prefix`` (where the PyPI ROS packages install them), without
importing any ROS package.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import yaml

from gra_bag.errors import BagError

_SEPARATOR = "=" * 80
_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 "
    "string wstring".split()
)


def normalise_type(msgtype: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> ``(pkg, Type)``.

    Raises
    ------
    BagError
        If ``msgtype`` has another form.
    """
    parts = msgtype.strip("/").split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise BagError(f"message type {msgtype!r} is not of the form 'pkg/msg/Type'")


def _share_dirs() -> list[Path]:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    return [Path(p) / "share" for p in dict.fromkeys(prefixes)]


def _interface_file(pkg: str, name: str, suffix: str) -> Path | None:
    for share in _share_dirs():
        candidate = share / pkg / "msg" / f"{name}{suffix}"
        if candidate.is_file():
            return candidate
    return None


def _msg_dependencies(text: str, pkg: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text as ``pkg/Type``, in order of appearance.

    Constants can only have primitive types, so the first token of each line decides.
    """
    deps: list[str] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line or line.startswith("---"):
            continue
        base = re.split(r"[\[<\s]", line, maxsplit=1)[0]
        if base in _PRIMITIVES:
            continue
        dep = "/".join(normalise_type(base if "/" in base else f"{pkg}/{base}"))
        if dep not in deps:
            deps.append(dep)
    return deps


def message_definition(msgtype: str) -> str:
    """Full ``ros2msg`` definition text of ``msgtype`` as rosbag2 stores it in MCAP schemas.

    The type's own ``.msg`` text comes first; every message type it uses, directly or not,
    follows once, depth first, each introduced by a line of 80 ``=`` and ``MSG: pkg/Type``.

    Raises
    ------
    BagError
        If a ``.msg`` file is not found under ``$AMENT_PREFIX_PATH`` or ``sys.prefix``.
    """
    seen: set[str] = set()

    def expand(pkg: str, name: str) -> str:
        path = _interface_file(pkg, name, ".msg")
        if path is None:
            raise BagError(f"no .msg definition installed for {pkg}/msg/{name}")
        text = path.read_text()
        out = text
        for dep in _msg_dependencies(text, pkg):
            if dep in seen:
                continue
            seen.add(dep)
            dpkg, dname = normalise_type(dep)
            out += f"\n{_SEPARATOR}\nMSG: {dep}\n" + expand(dpkg, dname)
        return out

    pkg, name = normalise_type(msgtype)
    seen.add(f"{pkg}/{name}")
    return expand(pkg, name)


def type_hash(msgtype: str) -> str:
    """The RIHS01 type hash of ``msgtype`` from its installed type description, or ``''``."""
    pkg, name = normalise_type(msgtype)
    path = _interface_file(pkg, name, ".json")
    if path is None:
        return ""
    try:
        hashes = yaml.safe_load(path.read_text()).get("type_hashes", [])
    except (OSError, yaml.YAMLError, AttributeError):
        return ""
    wanted = f"{pkg}/msg/{name}"
    return next((h["hash_string"] for h in hashes if h.get("type_name") == wanted), "")
