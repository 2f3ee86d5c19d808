"""Message definitions: the ``ros2msg`` schema text rosbag2 stores for each type.

The text is built as rosbag2_cpp's ``LocalMessageDefinitionSource::get_full_text`` builds
it: the ``.msg`` file of the type followed by every dependency, each after a line of 80
``=`` and ``MSG: pkg/Type`` (depth first, dependencies in sorted order, each once).
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

from dualarm_sim.recordings.errors import BagError

DELIMITER = "=" * 80 + "\n"
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string"}
# The regular expressions of rosbag2_cpp's LocalMessageDefinitionSource.
_TYPENAME = re.compile(r"^([a-zA-Z0-9_]+)/(?:msg/|srv/)?([a-zA-Z0-9_]+)$")
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")


def share_directory(package: str) -> Path:
    """``share/<package>`` of the ROS installation: ament_index, else ``sys.prefix/share``."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(package))
    except Exception:  # no AMENT_PREFIX_PATH (pip-installed ROS wheels) or unknown package
        pass
    for prefix in (sys.prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        if prefix and (Path(prefix) / "share" / package).is_dir():
            return Path(prefix) / "share" / package
    raise BagError(f"no share directory for ROS package '{package}' (searched ament_index and "
                   f"{sys.prefix}/share)")


def _msg_text(type_name: str) -> tuple[str, str]:
    m = _TYPENAME.match(type_name)
    if not m:
        raise BagError(f"message type name '{type_name}' not understood")
    path = share_directory(m.group(1)) / "msg" / f"{m.group(2)}.msg"
    try:
        return path.read_text(), m.group(1)
    except OSError as err:
        raise BagError(f"no .msg definition for {type_name}: {path}: {err.strerror}") from None


def _dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for m in _FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)  # rosbag2 keeps them in a std::set


def message_definition(type_name: str) -> str:
    """The full ``ros2msg`` schema text of ``type_name`` (e.g. ``sensor_msgs/msg/JointState``),
    built exactly as rosbag2_cpp's LocalMessageDefinitionSource::get_full_text does."""
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"reached max recursion depth resolving definition of {type_name}")
        text, package = _msg_text(name)
        out = text
        for dep in _dependencies(text, package):
            if dep not in seen:
                seen.add(dep)
                out += "\n" + DELIMITER + f"MSG: {dep}\n" + append(dep, depth - 1)
        return out

    return append(type_name, 50)
