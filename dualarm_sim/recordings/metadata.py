"""A bag's metadata: ``metadata.yaml`` read and checked in one place, or the same facts
built from the MCAP summaries, and run_all's record of the run.

``metadata.yaml`` is ``{rosbag2_bagfile_information: {...}}`` (rosbag2 ``yaml.hpp``). It is
read with PyYAML's safe loader, and every key a reader uses is checked for its kind before
anything uses it (:data:`SHAPE`): a file that is not YAML, not a map, or holds a key of
the wrong kind is refused with one line that names the file, the key and what it holds.
``relative_file_paths`` are checked by :func:`dualarm_sim.recordings.paths.locate`.

>>> md = check_metadata({"storage_identifier": "mcap", "relative_file_paths": ["b_0.mcap"],
...     "message_count": 0, "duration": {"nanoseconds": 0}, "starting_time": {"nanoseconds_since_epoch": 0},
...     "topics_with_message_count": []}, "metadata.yaml")
>>> check_metadata(dict(md, message_count="7"), "m.yaml")
Traceback (most recent call last):
...
dualarm_sim.recordings.errors.BadMetadata: m.yaml is not rosbag2 metadata: message_count is '7', not an integer
"""

from __future__ import annotations

import json
from pathlib import Path

from dualarm_sim.recordings.errors import BadMetadata

#: run_all gives the recorder the run's scenario, overrides, clock and duration as JSON; the
#: recorder stores it as the bag's custom_data under this key (:func:`run_info`).
RUN_INFO_KEY = "dualarm.run"
#: The recorder's own counts, as JSON, under this custom_data key.
RECORDER_STATS_KEY = "dualarm.recorder_stats"

_KINDS = {int: "an integer", str: "a string", list: "a list", dict: "a map"}
#: The keys of ``rosbag2_bagfile_information`` the readers use, and their kinds: a type, a
#: map of sub-keys, or ``[kind]`` for a list of that kind.
SHAPE = {"storage_identifier": str, "relative_file_paths": [str], "message_count": int,
         "duration": {"nanoseconds": int}, "starting_time": {"nanoseconds_since_epoch": int},
         "topics_with_message_count": [{"topic_metadata": {"name": str, "type": str, "serialization_format": str},
                                        "message_count": int}]}


def _check(node, shape, where: str, path) -> None:
    if isinstance(shape, dict):
        if not isinstance(node, dict):
            raise BadMetadata(f"{path} is not rosbag2 metadata: {where or 'the file'} is {_short(node)}, not a map")
        for key, sub in shape.items():
            if key not in node:
                raise BadMetadata(f"{path} is not rosbag2 metadata: it has no {(where + '.' if where else '') + key}")
            _check(node[key], sub, f"{where}.{key}" if where else key, path)
    elif isinstance(shape, list):
        if not isinstance(node, list):
            raise BadMetadata(f"{path} is not rosbag2 metadata: {where} is {_short(node)}, not a list")
        for i, item in enumerate(node):
            _check(item, shape[0], f"{where}[{i}]", path)
    elif not isinstance(node, shape) or (shape is int and isinstance(node, bool)):
        raise BadMetadata(f"{path} is not rosbag2 metadata: {where} is {_short(node)}, not {_KINDS[shape]}")


def _short(v) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def check_metadata(md, path) -> dict:
    """``md`` (``rosbag2_bagfile_information``) if it holds every key of :data:`SHAPE` of its
    kind, and ``custom_data`` is absent, null or a map of strings; else :class:`BadMetadata`."""
    _check(md, SHAPE, "", path)
    custom = md.get("custom_data")
    if custom is not None and not (isinstance(custom, dict)
                                   and all(isinstance(k, str) and isinstance(v, str) for k, v in custom.items())):
        raise BadMetadata(f"{path} is not rosbag2 metadata: custom_data is {_short(custom)}, not a map of strings")
    if not isinstance(md.get("ros_distro") or "", str):
        raise BadMetadata(f"{path} is not rosbag2 metadata: ros_distro is {_short(md['ros_distro'])}, not a string")
    return md


def read_metadata_yaml(path: Path) -> dict:
    """The checked ``rosbag2_bagfile_information`` of the file ``path`` (a ``metadata.yaml``)."""
    import yaml

    try:
        node = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except OSError as err:
        raise BadMetadata(f"cannot read {path}: {err.strerror or err}") from None
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise BadMetadata(f"{path} is not YAML ({err.problem}{where})") from None
    except (yaml.YAMLError, UnicodeDecodeError, RecursionError) as err:
        raise BadMetadata(f"{path} is not YAML ({type(err).__name__})") from None
    if not isinstance(node, dict) or not isinstance(node.get("rosbag2_bagfile_information"), dict):
        raise BadMetadata(f"{path} is not rosbag2 metadata (no rosbag2_bagfile_information map)")
    return check_metadata(node["rosbag2_bagfile_information"], path)


def merged_metadata(facts: list[dict], names: list[str]) -> dict:
    """The metadata rosbag2's MCAP storage reads from complete files' summaries
    (``MCAPStorage::read_metadata``), the topics of several files merged by name.

    ``facts``: per file, ``count``, ``start``, ``end`` (ns), ``topics`` (entries of
    ``topics_with_message_count``), ``ros_distro`` and ``custom_data`` of its rosbag2 record.
    """
    topics: dict[str, dict] = {}
    for fact in facts:
        for t in fact["topics"]:
            name = t["topic_metadata"]["name"]
            if name in topics:
                topics[name]["message_count"] += t["message_count"]
            else:
                topics[name] = t
    busy = [f for f in facts if f["count"]] or facts[:1]
    start = min(f["start"] for f in busy) if busy else 0
    end = max(f["end"] for f in busy) if busy else 0
    return {"storage_identifier": "mcap", "relative_file_paths": list(names),
            "duration": {"nanoseconds": end - start}, "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(f["count"] for f in facts), "topics_with_message_count": list(topics.values()),
            "custom_data": next((f["custom_data"] for f in facts if f["custom_data"]), None),
            "ros_distro": next((f["ros_distro"] for f in facts if f["ros_distro"]), "")}


def run_info(md: dict) -> dict | None:
    """run_all's record of the run (``custom_data`` :data:`RUN_INFO_KEY`): scenario, ``set``,
    ``params_file``, clock, duration; None if the bag has none or it is not a JSON map."""
    text = (md.get("custom_data") or {}).get(RUN_INFO_KEY)
    try:
        info = json.loads(text) if text else None
    except ValueError:
        return None
    return info if isinstance(info, dict) else None
