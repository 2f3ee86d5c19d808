"""A bag's messages and facts: raw CDR for playing, decoded dicts for the library's tools.

Every command that reads a bag goes through here: :func:`~.paths.locate` finds its files
(a directory or one ``.mcap``), :class:`~.container.McapFile` opens each one's summary
(refusing a file without one), and then

- :func:`bag_metadata`: ``metadata.yaml``, or the same facts from the MCAP summaries;
- :func:`bag_topics`: each topic's type, offered QoS and count, and the time range;
- :func:`raw_messages`: ``(topic, type, log_ns, publish_ns, sequence, cdr)`` in log-time order;
- :func:`decoded_messages`: the same with each message decoded by the ``ros2msg`` definition
  the file stores (:mod:`.cdr`), no ROS installation needed;
- :func:`read_recording`: a whole bag decoded, by topic (:class:`Recording`).

A channel whose messages are not ROS 2 CDR with a ``ros2msg`` schema is refused with one
line when a message of it is decoded; so is a message that does not match its definition.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from dualarm_sim.recordings.cdr import decode_cdr, parse_definitions
from dualarm_sim.recordings.container import McapFile
from dualarm_sim.recordings.errors import BadSchema, BagError
from dualarm_sim.recordings.metadata import merged_metadata
from dualarm_sim.recordings.paths import BagFiles, locate

#: rcl_interfaces/msg/ParameterType -> the field of a ParameterValue that holds it.
PARAMETER_FIELDS = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value",
                    5: "byte_array_value", 6: "bool_array_value", 7: "integer_array_value",
                    8: "double_array_value", 9: "string_array_value"}


def _bag(bag) -> BagFiles:
    return bag if isinstance(bag, BagFiles) else locate(bag)


def _open(bag: BagFiles, path: Path) -> McapFile:
    return McapFile(path, bag.path)


def parse_qos_string(text: str) -> list[dict]:
    """The profiles of a channel's ``offered_qos_profiles`` string (none for an empty one, or
    one that is not a YAML list of maps: the QoS is a hint, not worth refusing a bag for)."""
    import yaml

    try:
        v = yaml.safe_load(text) if text else []
    except (yaml.YAMLError, RecursionError):
        return []
    return v if isinstance(v, list) and all(isinstance(p, dict) for p in v) else []


def _rosbag2_record(f: McapFile) -> dict:
    """The decoded ``serialized_metadata`` of a file's ``rosbag2`` record (with its ``ROS_DISTRO``)."""
    import yaml

    rec = f.metadata("rosbag2") or {}
    try:
        node = yaml.safe_load(rec.get("serialized_metadata") or "") or {}
    except (yaml.YAMLError, RecursionError):
        node = {}
    node = node if isinstance(node, dict) else {}
    custom = node.get("custom_data")
    custom = custom if isinstance(custom, dict) and all(isinstance(v, str) for v in custom.values()) else None
    distro = node.get("ros_distro") if isinstance(node.get("ros_distro"), str) else ""
    return {"custom_data": custom, "ros_distro": distro or rec.get("ROS_DISTRO", "")}


def file_facts(f: McapFile) -> dict:
    """One MCAP file's summary as :func:`~.metadata.merged_metadata` takes it."""
    s = f.summary
    stats = s.statistics
    topics = []
    for c in sorted(s.channels.values(), key=lambda c: c.id):
        schema = s.schemas.get(c.schema_id)
        topics.append({"topic_metadata": {
            "name": c.topic, "type": schema.name if schema else "", "serialization_format": c.message_encoding,
            "offered_qos_profiles": parse_qos_string(c.metadata.get("offered_qos_profiles", "")),
            "type_description_hash": c.metadata.get("topic_type_hash", "")},
            "message_count": int(stats.channel_message_counts.get(c.id, 0))})
    return {"count": stats.message_count, "start": stats.message_start_time, "end": stats.message_end_time,
            "topics": topics, **_rosbag2_record(f)}


def bag_metadata(bag) -> dict:
    """The bag's ``rosbag2_bagfile_information``: ``metadata.yaml`` (every file's summary is
    checked to be there), else built from the MCAP summaries as rosbag2 does for one file."""
    bag = _bag(bag)
    facts = []
    for path in bag.files:
        with _open(bag, path) as f:
            facts.append(file_facts(f) if bag.metadata_yaml is None else None)
    if bag.metadata_yaml is not None:
        return bag.metadata_yaml
    names = [str(bag.path)] if bag.single_file else [p.name for p in bag.files]
    return merged_metadata(facts, names)


class BagTopic:
    """One topic of the bag: name, type, offered QoS profiles and message count."""

    __slots__ = ("name", "type_name", "offers", "count")

    def __init__(self, name: str, type_name: str, offers: list[dict], count: int):
        self.name, self.type_name, self.offers, self.count = name, type_name, offers, count


def bag_topics(bag) -> tuple[dict[str, BagTopic], int, int]:
    """Topics (name -> :class:`BagTopic`), first and last log time (ns), from the MCAP summaries."""
    bag = _bag(bag)
    topics: dict[str, BagTopic] = {}
    start = end = None
    for path in bag.files:
        with _open(bag, path) as f:
            s = f.summary
            for cid, ch in s.channels.items():
                schema = s.schemas.get(ch.schema_id)
                t = topics.setdefault(ch.topic, BagTopic(ch.topic, schema.name if schema else "", parse_qos_string(
                    ch.metadata.get("offered_qos_profiles", "")), 0))
                t.count += s.statistics.channel_message_counts.get(cid, 0)
            if s.statistics.message_count:
                start = s.statistics.message_start_time if start is None else min(start, s.statistics.message_start_time)
                end = s.statistics.message_end_time if end is None else max(end, s.statistics.message_end_time)
    return topics, start or 0, end or 0


def raw_messages(bag, topics=None):
    """Yield ``(topic, type name, log_ns, publish_ns, sequence, cdr bytes)`` in log-time order
    per file (only ``topics`` if given)."""
    bag = _bag(bag)
    for path in bag.files:
        with _open(bag, path) as f:
            schemas = f.summary.schemas
            for ch, m in f.messages(topics):
                schema = schemas.get(ch.schema_id)
                yield ch.topic, schema.name if schema else "", m.log_time, m.publish_time, m.sequence, m.data


def _decoder(f: McapFile, ch):
    """``decode(data) -> dict`` for the messages of channel ``ch``; BadSchema if it is not ROS 2 CDR."""
    schema = f.summary.schemas.get(ch.schema_id)
    where = f"{f.path}: topic {ch.topic}"
    if schema is None:
        raise BadSchema(f"{where} has no schema: its messages cannot be decoded")
    if ch.message_encoding != "cdr" or schema.encoding != "ros2msg":
        raise BadSchema(f"{where}: schema {schema.name!r} is {schema.encoding!r} with {ch.message_encoding!r} "
                        "messages: only ROS 2 messages (ros2msg, cdr) are decoded")
    try:
        defs = parse_definitions(schema.name, schema.data.decode("utf-8"))
    except UnicodeDecodeError:
        raise BadSchema(f"{where}: the schema of {schema.name} is not UTF-8 text") from None
    except BadSchema as err:
        raise BadSchema(f"{where}: {err}") from None

    def decode(data: bytes) -> dict:
        try:
            return decode_cdr(defs, schema.name, data)
        except BadSchema as err:
            raise BadSchema(f"{where}: {err}") from None

    return decode


def decoded_messages(bag, topics=None):
    """Yield ``(topic, log_ns, publish_ns, sequence, message dict)`` in log-time order per file."""
    bag = _bag(bag)
    for path in bag.files:
        with _open(bag, path) as f:
            decoders = {}
            for ch, m in f.messages(topics):
                dec = decoders.get(ch.id)
                if dec is None:
                    dec = decoders[ch.id] = _decoder(f, ch)
                yield ch.topic, m.log_time, m.publish_time, m.sequence, dec(m.data)


def parameter_value(value: dict):
    """A decoded ``rcl_interfaces/msg/ParameterValue`` as plain Python (None when not set)."""
    name = PARAMETER_FIELDS.get(value.get("type"))
    return None if name is None else value.get(name)


@dataclass
class Recording:
    """A bag decoded: where it is, its metadata, and its messages by topic, each
    ``(log_ns, publish_ns, sequence, message dict)`` in log-time order."""

    bag: BagFiles
    metadata: dict
    messages: dict = field(default_factory=dict)

    @property
    def path(self) -> Path:
        return self.bag.path

    def of(self, topic: str) -> list:
        return self.messages.get(topic, [])

    def declared(self, node: str) -> dict:
        """The parameters ``node`` declared on ``/parameter_events`` (its start-up values)."""
        out = {}
        for _log, _pub, _seq, m in self.of("/parameter_events"):
            if m["node"] == node:
                out.update({p["name"]: parameter_value(p["value"]) for p in m["new_parameters"]})
        return out

    def changes(self, node: str) -> list[tuple[int, dict]]:
        """``[(log_ns, {name: value})]``: each live set of ``node``'s parameters (None: deleted)."""
        out = []
        for log, _pub, _seq, m in self.of("/parameter_events"):
            if m["node"] == node and (m["changed_parameters"] or m["deleted_parameters"]):
                values = {p["name"]: parameter_value(p["value"]) for p in m["changed_parameters"]}
                values.update({p["name"]: None for p in m["deleted_parameters"]})
                out.append((log, values))
        return out

    def epoch_ns(self) -> int:
        """Plant time 0 as a stamp (ns). The launcher hands every node the same ``epoch_ns``,
        which they declare; the sim clock counts plant time from 0; else the reference node
        stamps every window with its epoch; else the first state is tick 0."""
        if self.clock() == "sim":
            return 0
        for node in ("/controller", "/plant", "/reference"):
            if self.declared(node).get("epoch_ns"):
                return int(self.declared(node)["epoch_ns"])
        for topic in ("/reference/trajectory", "/joint_states"):
            if self.of(topic):
                s = self.of(topic)[0][3]["header"]["stamp"]
                return s["sec"] * 1_000_000_000 + s["nanosec"]
        return 0

    def clock(self) -> str:
        """``"sim"`` for a lockstep graph (declared, or ``/clock`` recorded and no epoch declared), else ``"wall"``."""
        declared = [self.declared(n) for n in ("/controller", "/plant")]
        if any(d.get("lockstep") for d in declared):
            return "sim"
        if self.of("/clock") and not any(d.get("epoch_ns") for d in declared):
            return "sim"
        return "wall"


def read_recording(bag, topics=None) -> Recording:
    """Every message of ``bag`` (a path or :class:`~.paths.BagFiles`), decoded: a :class:`Recording`."""
    bag = _bag(bag)
    rec = Recording(bag, bag_metadata(bag))
    for topic, log, pub, seq, m in decoded_messages(bag, topics):
        rec.messages.setdefault(topic, []).append((log, pub, seq, m))
    return rec


__all__ = ["BagError", "BagTopic", "Recording", "bag_metadata", "bag_topics", "decoded_messages", "file_facts",
           "parameter_value", "parse_qos_string", "raw_messages", "read_recording"]
