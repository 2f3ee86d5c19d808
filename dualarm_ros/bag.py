"""rosbag2-compatible MCAP bags: the layout ``ros2 bag record -s mcap`` (Jazzy) writes.

A bag is a directory ``DIR`` holding ``DIR/<basename>_0.mcap`` and ``DIR/metadata.yaml``,
laid out as rosbag2 Jazzy does it (rosbag2_storage ``yaml.hpp``, ``qos.cpp``,
rosbag2_storage_mcap ``mcap_storage.cpp``, rosbag2_cpp ``sequential_writer.cpp`` and
``local_message_definition_source.cpp``):

- MCAP profile ``ros2``; one schema per type, encoding ``ros2msg``, its text the ``.msg``
  file of the type followed by every dependency, each after a line of 80 ``=`` and
  ``MSG: pkg/Type`` (depth first, dependencies in sorted order, each once);
- one channel per topic, message encoding ``cdr``, channel metadata
  ``offered_qos_profiles`` (the YAML rosbag2 serialises, metadata version 9) and
  ``topic_type_hash`` (``RIHS01_...``);
- a metadata record ``rosbag2`` with key ``serialized_metadata`` (the bag metadata as
  YAML), written when the bag opens and again when it closes;
- ``metadata.yaml``: ``rosbag2_bagfile_information``, version 9.

Unlike rosbag2's default (uncompressed, unchunked CRCs) the MCAP is chunked and
zstd-compressed, and each message's ``sequence`` holds the publisher's DDS sequence
number (rosbag2 Jazzy writes 0 there), so gaps in a recording are visible.

This module holds no ROS node: it writes, repairs and reads bags (numpy-free, rclpy-free,
apart from the optional type lookup in :func:`message_definition`).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import sys
import time
from pathlib import Path

#: Below this much free space in the bag's file system the recorder refuses to start.
MIN_FREE_BYTES = 200 * 1024 * 1024
#: Uncompressed bytes per MCAP chunk; a chunk is also closed every ``flush_interval``.
CHUNK_BYTES = 1024 * 1024
METADATA_VERSION = 9
STORAGE_ID = "mcap"
DELIMITER = "=" * 80 + "\n"
#: rmw's RMW_DURATION_INFINITE as rosbag2 writes it (sec, nsec).
INFINITE = (9223372036, 854775807)
_INFINITE_NS = 9223372036854775807


class BagError(RuntimeError):
    """A bag could not be created, written or repaired; the message names path and reason."""


# ------------------------------------------------------------- message definitions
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


# ------------------------------------------------------------------ YAML (yaml-cpp style)
_PLAIN = re.compile(r"^[A-Za-z_/][A-Za-z0-9_/.\-]*$")
_RESERVED = {"true", "false", "yes", "no", "on", "off", "null", "y", "n", "~"}


def _scalar(v) -> str:
    if v is None:
        return "~"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    s = str(v)
    if _PLAIN.match(s) and s.lower() not in _RESERVED:
        return s
    return json.dumps(s)  # a valid YAML double-quoted scalar


def dump_yaml(node, indent: int = 0) -> str:
    """Block YAML the way yaml-cpp's emitter writes it (maps in insertion order, sequences
    under a map key indented by two, no trailing newline)."""
    return "\n".join(_lines(node, indent))


def _lines(node, indent: int) -> list[str]:
    pad = " " * indent
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            if isinstance(v, dict) and v:
                out.append(f"{pad}{k}:")
                out += _lines(v, indent + 2)
            elif isinstance(v, list) and v:
                out.append(f"{pad}{k}:")
                out += _lines(v, indent + 2)
            elif isinstance(v, (dict, list)):
                out.append(f"{pad}{k}: {'{}' if isinstance(v, dict) else '[]'}")
            else:
                out.append(f"{pad}{k}: {_scalar(v)}")
    elif isinstance(node, list):
        for item in node:
            if isinstance(item, (dict, list)) and item:
                sub = _lines(item, indent + 2)
                out.append(f"{pad}- {sub[0].lstrip()}")
                out += sub[1:]
            else:
                out.append(f"{pad}- {_scalar(item)}")
    else:
        out.append(pad + _scalar(node))
    return out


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
    """``serialize_rclcpp_qos_vector``: the channel metadata value ``offered_qos_profiles``."""
    return dump_yaml(profiles) if profiles else "[]"


def parse_qos_string(text: str) -> list[dict]:
    import yaml

    v = yaml.safe_load(text) if text else []
    return v or []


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


def write_metadata_yaml(bag_dir: Path, metadata: dict) -> Path:
    """``metadata.yaml``, written atomically (a temporary file, then rename)."""
    path = Path(bag_dir) / "metadata.yaml"
    tmp = path.with_suffix(".yaml.tmp")
    try:
        tmp.write_text(dump_yaml({"rosbag2_bagfile_information": metadata}))
        os.replace(tmp, path)
    except OSError as err:
        raise BagError(f"cannot write {path}: {err.strerror or err}") from None
    return path


# ----------------------------------------------------------------------- writer
def preflight(bag_dir: Path, min_free_bytes: int = MIN_FREE_BYTES) -> Path:
    """Check that a bag can be written at ``bag_dir``; create the directory.

    Raises BagError naming the path and the reason: the directory exists and is not empty,
    cannot be created or written, or its file system has less than ``min_free_bytes`` free.
    """
    bag_dir = Path(bag_dir).absolute()
    if bag_dir.exists() and not bag_dir.is_dir():
        raise BagError(f"cannot record to {bag_dir}: it exists and is not a directory")
    if bag_dir.is_dir() and any(bag_dir.iterdir()):
        raise BagError(f"cannot record to {bag_dir}: the directory exists and is not empty "
                       "(a bag is never overwritten)")
    existing = bag_dir
    while not existing.exists():  # free space where the directory will be, before creating it
        existing = existing.parent
    free = shutil.disk_usage(existing).free
    if free < min_free_bytes:
        raise BagError(f"cannot record to {bag_dir}: only {free / 2**20:.1f} MiB free on its file "
                       f"system, at least {min_free_bytes / 2**20:.0f} MiB required")
    try:
        bag_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise BagError(f"cannot create bag directory {bag_dir}: {err.strerror or err}") from None
    if not os.access(bag_dir, os.W_OK | os.X_OK):
        raise BagError(f"cannot record to {bag_dir}: the directory is not writable")
    return bag_dir


class BagWriter:
    """Writes one rosbag2 MCAP bag. Not thread-safe: one thread owns it.

    ``add_topic`` registers a topic (schema + channel), ``write`` adds a message,
    ``flush`` closes the open chunk and flushes the file (bounding what a SIGKILL loses),
    ``close`` writes the MCAP summary and ``metadata.yaml``.
    """

    def __init__(self, bag_dir, compression: str = "zstd", chunk_bytes: int = CHUNK_BYTES,
                 min_free_bytes: int = MIN_FREE_BYTES, custom_data: dict | None = None):
        from mcap.writer import CompressionType, Writer

        self.dir = preflight(bag_dir, min_free_bytes)
        self.file_name = f"{self.dir.name}_0.mcap"
        self.path = self.dir / self.file_name
        self.custom_data = dict(custom_data or {})
        self.chunk_bytes = chunk_bytes
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
        try:
            self._file = open(self.path, "xb", buffering=1 << 16)
        except OSError as err:
            raise BagError(f"cannot create {self.path}: {err.strerror or err}") from None
        # Chunks are closed by this class (size or time), never by the mcap writer itself.
        self._w = Writer(self._file, chunk_size=1 << 62, compression=comp[compression],
                         enable_crcs=True)
        self._w.start(profile="ros2", library=f"dualarm_ros.bag (python mcap)")
        self.schemas: dict[str, int] = {}
        self.topics: dict[int, dict] = {}  # channel id -> topic dict (with message_count)
        self.start_ns = None
        self.end_ns = None
        self.bytes_written = 0
        self._open_bytes = 0
        self.closed = False
        # As rosbag2's SequentialWriter::open: the initial metadata, in the data section.
        self._w.add_metadata("rosbag2", {"serialized_metadata": dump_yaml(self.metadata())})
        self._w.flush()
        self._file.flush()

    def add_topic(self, name: str, type_name: str, offered_qos: list[dict], type_hash: str = "") -> int:
        if type_name not in self.schemas:
            text = message_definition(type_name)
            self.schemas[type_name] = self._w.register_schema(type_name, "ros2msg", text.encode())
        cid = self._w.register_channel(name, "cdr", self.schemas[type_name],
                                       {"offered_qos_profiles": qos_string(offered_qos),
                                        "topic_type_hash": type_hash})
        self.topics[cid] = {"name": name, "type": type_name, "offered_qos_profiles": offered_qos,
                            "type_description_hash": type_hash, "message_count": 0}
        return cid

    def write(self, channel_id: int, data: bytes, log_ns: int, publish_ns: int, sequence: int = 0) -> None:
        self._w.add_message(channel_id, log_ns, data, publish_ns, sequence & 0xFFFFFFFF)
        self.topics[channel_id]["message_count"] += 1
        if self.start_ns is None or log_ns < self.start_ns:
            self.start_ns = log_ns
        if self.end_ns is None or log_ns > self.end_ns:
            self.end_ns = log_ns
        self._open_bytes += len(data) + 31
        if self._open_bytes >= self.chunk_bytes:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk (compressed, indexed) and push it to the file."""
        if self._open_bytes:
            self.bytes_written += self._open_bytes
            self._open_bytes = 0
        self._w.flush()
        self._file.flush()

    def metadata(self) -> dict:
        return bag_metadata(self.file_name, list(self.topics.values()), self.start_ns, self.end_ns,
                            self.custom_data)

    def close(self) -> dict:
        """Finish the MCAP (summary, footer) and write metadata.yaml; returns the metadata."""
        if self.closed:
            return self.metadata()
        self.closed = True
        md = self.metadata()
        try:
            self._w.flush()
            self._w.add_metadata("rosbag2", {"serialized_metadata": dump_yaml(md)})
            self._w.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
        except OSError as err:
            raise BagError(f"cannot finish {self.path}: {err.strerror or err}") from None
        write_metadata_yaml(self.dir, md)
        return md


# ----------------------------------------------------------------------- reading
def mcap_files(bag_dir) -> list[Path]:
    bag_dir = Path(bag_dir)
    md = bag_dir / "metadata.yaml"
    if md.exists():
        import yaml

        info = yaml.safe_load(md.read_text())["rosbag2_bagfile_information"]
        return [bag_dir / p for p in info["relative_file_paths"]]
    files = sorted(bag_dir.glob("*.mcap"))
    if not files:
        raise BagError(f"{bag_dir}: no metadata.yaml and no .mcap file")
    return files


def read_messages(bag_dir, topics=None):
    """Yield (topic, type name, log_ns, publish_ns, sequence, cdr bytes) in log-time order."""
    from mcap.reader import make_reader

    for path in mcap_files(bag_dir):
        with open(path, "rb") as f:
            reader = make_reader(f)
            for schema, channel, msg in reader.iter_messages(topics=topics):
                yield channel.topic, schema.name, msg.log_time, msg.publish_time, msg.sequence, msg.data


def summary_ok(path: Path) -> bool:
    """True if the MCAP file ends with a readable summary and footer."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            s = make_reader(f).get_summary()
        return s is not None and s.statistics is not None
    except Exception:
        return False


# ------------------------------------------------------------------------- repair
def _salvage(path: Path):
    """Every complete record of a (possibly truncated) MCAP, in file order.

    Returns (schemas, channels, messages, rosbag2 metadata dict or None, error or None);
    a chunk cut short (or failing its CRC) ends the salvage: at most the open chunk is lost.
    """
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    schemas, channels, messages, meta, error = {}, {}, [], None, None
    with open(path, "rb") as f:
        reader = StreamReader(f, emit_chunks=False, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    messages.append(rec)
                elif isinstance(rec, Metadata) and rec.name == "rosbag2":
                    meta = rec.metadata
        except Exception as err:  # truncated or corrupt tail
            error = f"{type(err).__name__}: {err}"
    return schemas, channels, messages, meta, error


def repair(bag_dir, compression: str = "zstd") -> dict:
    """Make a bag whose recorder was killed readable again; returns a report dict.

    The MCAP is rewritten from its complete records when its summary is missing
    (the truncated original is replaced only after the new file is complete), and
    ``metadata.yaml`` is rebuilt from the MCAP (channels, schemas, counts, times), keeping
    ``custom_data`` and ``ros_distro`` from the file's ``rosbag2`` metadata record.
    """
    bag_dir = Path(bag_dir)
    files = sorted(bag_dir.glob("*.mcap"))
    if not files:
        raise BagError(f"cannot repair {bag_dir}: no .mcap file in it")
    path = files[0]
    report = {"file": str(path), "rewritten": False}
    if not summary_ok(path):
        schemas, channels, messages, meta, error = _salvage(path)
        report.update(rewritten=True, salvage_stopped_at=error, messages_salvaged=len(messages))
        tmp = path.with_suffix(".mcap.repairing")
        try:
            _rewrite(tmp, schemas, channels, messages, meta, compression)
        except OSError as err:
            tmp.unlink(missing_ok=True)
            raise BagError(f"cannot repair {path}: writing the repaired copy {tmp} failed: "
                           f"{err.strerror or err} (it needs about as much free space as the original)") from None
        os.replace(tmp, path)
    return _rebuild_metadata(bag_dir, path, report)


def _rewrite(tmp: Path, schemas, channels, messages, meta, compression: str) -> None:
    from mcap.writer import CompressionType, Writer

    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    with open(tmp, "wb") as f:
        w = Writer(f, chunk_size=CHUNK_BYTES, compression=comp[compression])
        w.start(profile="ros2", library="dualarm_ros.bag repair (python mcap)")
        sid = {s.id: w.register_schema(s.name, s.encoding, s.data) for s in schemas.values()}
        cid = {c.id: w.register_channel(c.topic, c.message_encoding, sid.get(c.schema_id, 0), c.metadata)
               for c in channels.values()}
        if meta is not None:
            w.add_metadata("rosbag2", meta)
        for m in sorted(messages, key=lambda m: m.log_time):
            w.add_message(cid[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()
        os.fsync(f.fileno())


def _rebuild_metadata(bag_dir: Path, path: Path, report: dict) -> dict:
    """metadata.yaml from a complete MCAP (channels, schemas, statistics, rosbag2 record)."""
    import yaml
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        meta = None
        for m in reader.iter_metadata():
            if m.name == "rosbag2":
                meta = m.metadata
    custom, distro = None, None
    if meta and meta.get("serialized_metadata"):
        old = yaml.safe_load(meta["serialized_metadata"]) or {}
        custom, distro = old.get("custom_data"), old.get("ros_distro")
    stats = summary.statistics
    topics = []
    for c in sorted(summary.channels.values(), key=lambda c: c.id):
        topics.append({"name": c.topic, "type": summary.schemas[c.schema_id].name,
                       "offered_qos_profiles": parse_qos_string(c.metadata.get("offered_qos_profiles", "")),
                       "type_description_hash": c.metadata.get("topic_type_hash", ""),
                       "message_count": int(stats.channel_message_counts.get(c.id, 0))})
    custom = dict(custom or {})
    custom["dualarm.repaired"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    empty = stats.message_count == 0
    md = bag_metadata(path.name, topics, None if empty else stats.message_start_time,
                      None if empty else stats.message_end_time, custom, distro)
    write_metadata_yaml(bag_dir, md)
    report.update(message_count=stats.message_count, topics={t["name"]: t["message_count"] for t in topics})
    return report
