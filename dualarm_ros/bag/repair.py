"""Repair: make a bag whose recorder was killed readable again.

After a SIGKILL the MCAP has no summary and the bag no ``metadata.yaml``. Every complete
record is salvaged (a chunk cut short or failing its CRC ends the salvage, so at most the
open chunk is lost), the MCAP is rewritten from them, and ``metadata.yaml`` is rebuilt
from the MCAP's channels, schemas and statistics.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import yaml

from .compression import compression_type
from .errors import BagError
from .metadata import bag_metadata, parse_qos_string, write_metadata_yaml
from .reader import summary_ok
from .writer import CHUNK_BYTES


def repair(bag_dir, compression: str = "zstd") -> dict:
    """Make a bag whose recorder was killed readable again; returns a report dict.

    The MCAP is rewritten from its complete records when its summary is missing
    (the truncated original is replaced only after the new file is complete), and
    ``metadata.yaml`` is rebuilt from the MCAP (channels, schemas, counts, times), keeping
    ``custom_data`` and ``ros_distro`` from the file's ``rosbag2`` metadata record.
    ``compression`` (a name of :data:`~dualarm_ros.bag.compression.COMPRESSION`) is that
    of the rewritten chunks.
    """
    comp = compression_type(compression)  # a bad name fails before anything is touched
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
            _rewrite(tmp, schemas, channels, messages, meta, comp)
        except OSError as err:
            tmp.unlink(missing_ok=True)
            raise BagError(f"cannot repair {path}: writing the repaired copy {tmp} failed: "
                           f"{err.strerror or err} (it needs about as much free space as the original)") from None
        os.replace(tmp, path)
    return _rebuild_metadata(bag_dir, path, report)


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


def _rewrite(tmp: Path, schemas, channels, messages, meta, compression) -> None:
    from mcap.writer import Writer

    with open(tmp, "wb") as f:
        w = Writer(f, chunk_size=CHUNK_BYTES, compression=compression)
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
