"""Bag metadata: ``metadata.yaml``, the ``serialized_metadata`` record and QoS strings.

What rosbag2 Jazzy writes and reads (rosbag2_storage ``yaml.hpp``, ``qos.cpp``,
``metadata_io.cpp``; rosbag2_storage_mcap ``mcap_storage.cpp``), metadata version 9:

- ``metadata.yaml`` is ``{rosbag2_bagfile_information: BagMetadata}``, keys in the order
  ``convert<BagMetadata>::encode`` inserts them (:func:`bag_metadata` builds that dict);
- in it, ``offered_qos_profiles`` of a topic is a YAML *sequence* of profiles: for
  version >= 9 the reader decodes it with ``decode_for_version<std::vector<rclcpp::QoS>>``,
  which refuses anything but a sequence (the string form is for versions 4 to 8);
- the MCAP channel metadata ``offered_qos_profiles`` is a *string*, that same sequence
  dumped as YAML (``serialize_rclcpp_qos_vector``: :func:`qos_string`);
- a QoS profile holds the policies as strings (``keep_last``, ``reliable``, ...) and each
  duration as ``{sec, nsec}``; an infinite one is rmw's ``RMW_DURATION_INFINITE``,
  ``sec: 9223372036, nsec: 854775807``;
- an empty ``custom_data`` is a null node (``~``); values are strings.

The text is laid out the way yaml-cpp's emitter writes it (PyYAML with the dumper below):
block style, keys in insertion order, a sequence indented by two under its key, strings
plain unless they need quotes and then double-quoted, null as ``~``, no trailing newline.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import yaml

from dualarm_sim.recordings.errors import BagError

METADATA_VERSION = 9
STORAGE_ID = "mcap"
#: rmw's RMW_DURATION_INFINITE as rosbag2 writes it (sec, nsec).
INFINITE = (9223372036, 854775807)
_INFINITE_NS = 9223372036854775807


# ------------------------------------------------------------------ YAML (yaml-cpp style)
# A string is written plain only when it cannot be read back as anything but this string
# (names, types, hashes, file names); anything else is double-quoted, as yaml-cpp does.
_PLAIN = re.compile(r"^[A-Za-z_/][A-Za-z0-9_/.\-]*$")
_RESERVED = {"true", "false", "yes", "no", "on", "off", "null", "y", "n", "~"}


class _YamlCppDumper(yaml.SafeDumper):
    """PyYAML's safe dumper with yaml-cpp's block layout."""

    def increase_indent(self, flow=False, indentless=False):
        # PyYAML writes a sequence under a map key at the key's column; yaml-cpp indents it.
        return super().increase_indent(flow, False)

    def ignore_aliases(self, data):
        # One QoS list shared by two topics is written twice, never as an anchor and alias.
        return True


#: run_all gives the recorder the run's scenario, overrides, clock and duration as JSON in
#: this environment variable; the recorder stores it as the bag's custom_data
#: (:data:`~dualarm_sim.recordings.metadata.RUN_INFO_KEY`, read by
#: :func:`~dualarm_sim.recordings.metadata.run_info`), so tools that name or rebuild a run need no guess.
RUN_INFO_ENV = "DUALARM_RUN_INFO"


def _represent_str(dumper, s: str):
    style = None if _PLAIN.match(s) and s.lower() not in _RESERVED else '"'
    return dumper.represent_scalar("tag:yaml.org,2002:str", s, style=style)


def _represent_none(dumper, _):
    return dumper.represent_scalar("tag:yaml.org,2002:null", "~")


_YamlCppDumper.add_representer(str, _represent_str)
_YamlCppDumper.add_representer(type(None), _represent_none)


def dump_yaml(node: dict | list) -> str:
    """Block YAML of a dict or list the way yaml-cpp's emitter writes it (see the module
    docstring); an empty list is ``[]``, an empty dict ``{}``.

    >>> print(dump_yaml({"files": [{"path": "b_0.mcap", "message_count": 3}],
    ...                  "compression_format": "", "custom_data": None}))
    files:
      - path: b_0.mcap
        message_count: 3
    compression_format: ""
    custom_data: ~
    """
    text = yaml.dump(node, Dumper=_YamlCppDumper, sort_keys=False, default_flow_style=False,
                     width=float("inf"), allow_unicode=False)
    return text.removesuffix("\n")  # yaml-cpp ends without a newline


# -------------------------------------------------------------------------- QoS
_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown", 4: "best_available"}
_DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown", 4: "best_available"}
_LIVELINESS = {0: "system_default", 1: "automatic", 3: "manual_by_topic", 4: "unknown", 5: "best_available"}


def _time(ns: int) -> dict:
    if ns >= _INFINITE_NS:
        return {"sec": INFINITE[0], "nsec": INFINITE[1]}
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_node(qos) -> dict:
    """One offered QoS profile (an rclpy QoSProfile) as rosbag2's metadata version 9 writes it."""
    return {"history": _HISTORY.get(int(qos.history), "unknown"), "depth": int(qos.depth),
            "reliability": _RELIABILITY.get(int(qos.reliability), "unknown"),
            "durability": _DURABILITY.get(int(qos.durability), "unknown"),
            "deadline": _time(qos.deadline.nanoseconds), "lifespan": _time(qos.lifespan.nanoseconds),
            "liveliness": _LIVELINESS.get(int(qos.liveliness), "unknown"),
            "liveliness_lease_duration": _time(qos.liveliness_lease_duration.nanoseconds),
            "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions)}


def qos_string(profiles: list[dict]) -> str:
    """``serialize_rclcpp_qos_vector``: the channel metadata value ``offered_qos_profiles``
    (``[]`` for no profile)."""
    return dump_yaml(list(profiles))


# --------------------------------------------------------------------- metadata
def bag_metadata(file_name: str, topics: list[dict], start_ns: int | None, end_ns: int | None,
                 custom_data: dict | None = None, ros_distro: str | None = None) -> dict:
    """``rosbag2_storage::BagMetadata`` as a dict in yaml.hpp's key order.

    ``topics``: dicts with name, type, offered_qos_profiles (list of :func:`qos_node`),
    type_description_hash, message_count. ``start_ns``/``end_ns``: first and last log time
    (None for an empty bag: rosbag2 then writes the largest time point and duration 0).
    """
    count = sum(t["message_count"] for t in topics)
    start = start_ns if start_ns is not None else _INFINITE_NS
    duration = (end_ns - start_ns) if start_ns is not None else 0
    tw = [{"topic_metadata": {"name": t["name"], "type": t["type"], "serialization_format": "cdr",
                              "offered_qos_profiles": t["offered_qos_profiles"],
                              "type_description_hash": t.get("type_description_hash", "")},
           "message_count": t["message_count"]} for t in topics]
    return {"version": METADATA_VERSION, "storage_identifier": STORAGE_ID,
            "duration": {"nanoseconds": duration}, "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count, "topics_with_message_count": tw,
            "compression_format": "", "compression_mode": "",
            "relative_file_paths": [file_name],
            "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": count}],
            "custom_data": dict(custom_data) if custom_data else None,
            "ros_distro": ros_distro if ros_distro is not None else default_ros_distro()}


def default_ros_distro() -> str:
    """``$ROS_DISTRO`` as rosbag2 stores it; the ROS wheels here are Jazzy when it is unset."""
    return os.environ.get("ROS_DISTRO") or "jazzy"


def serialized_metadata(metadata: dict) -> str:
    """The ``serialized_metadata`` value of the MCAP ``rosbag2`` metadata record."""
    return dump_yaml(metadata)


def write_metadata_yaml(bag_dir: Path, metadata: dict) -> Path:
    """``metadata.yaml``, written atomically (a temporary file, then rename)."""
    path = Path(bag_dir) / "metadata.yaml"
    tmp = path.with_suffix(".yaml.tmp")
    try:
        tmp.write_text(dump_yaml({"rosbag2_bagfile_information": metadata}), encoding="utf-8")
        os.replace(tmp, path)
    except OSError as err:
        raise BagError(f"cannot write {path}: {err.strerror or err}") from None
    return path
