"""Repair: make a bag whose recorder was killed readable again.

After a SIGKILL the MCAP has no summary and the bag no ``metadata.yaml``. Every complete
record is salvaged (:func:`dualarm_sim.recordings.container.salvage`: a record cut short or
a chunk failing its CRC ends the salvage, so at most the open chunk is lost), the MCAP is
rewritten from them, and ``metadata.yaml`` is rebuilt from the MCAP's channels, schemas and
statistics. A file that is not MCAP, or holds no complete record, is refused and left as it is.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from dualarm_sim.recordings.container import McapFile, has_summary, salvage
from dualarm_sim.recordings.errors import BagError, NoSuchBag, NotABag
from dualarm_sim.recordings.paths import is_mcap
from dualarm_sim.recordings.reader import file_facts

from .compression import compression_type
from .metadata import bag_metadata, write_metadata_yaml
from .writer import CHUNK_BYTES


def repair(bag, compression: str = "zstd") -> dict:
    """Make a bag whose recorder was killed readable again; returns a report dict.

    ``bag`` is a bag directory (its first ``.mcap``; ``metadata.yaml`` is rebuilt) or one
    ``.mcap`` file (rewritten alone). The MCAP is rewritten from its complete records when
    its summary is missing (the truncated original is replaced only after the new file is
    complete), and ``metadata.yaml`` is rebuilt from the MCAP (channels, schemas, counts,
    times), keeping ``custom_data`` and ``ros_distro`` from the file's ``rosbag2`` metadata
    record. ``compression`` (a name of :data:`~dualarm_ros.bag.compression.COMPRESSION`) is
    that of the rewritten chunks.
    """
    comp = compression_type(compression)  # a bad name fails before anything is touched
    bag = Path(bag)
    if not bag.exists():
        raise NoSuchBag(f"cannot repair {bag}: no such path")
    if bag.is_file():
        path = bag
    else:
        files = sorted(p for p in bag.glob("*.mcap") if p.is_file())
        if not files:
            raise NotABag(f"cannot repair {bag}: no .mcap file in it")
        path = files[0]
    if not is_mcap(path):
        raise NotABag(f"cannot repair {path}: not an MCAP file (it does not start with the MCAP magic); left as it is")
    report = {"file": str(path), "rewritten": False}
    if not has_summary(path):
        schemas, channels, messages, meta, error = salvage(path)
        if not (schemas or channels or messages or meta):
            raise BagError(f"cannot repair {path}: it holds no complete MCAP record ({error or 'nothing after the magic'})"
                           "; left as it is")
        report.update(rewritten=True, salvage_stopped_at=error, messages_salvaged=len(messages))
        tmp = path.with_suffix(".mcap.repairing")
        try:
            _rewrite(tmp, schemas, channels, messages, meta, comp)
        except OSError as err:
            tmp.unlink(missing_ok=True)
            raise BagError(f"cannot repair {path}: writing the repaired copy {tmp} failed: "
                           f"{err.strerror or err} (it needs about as much free space as the original)") from None
        os.replace(tmp, path)
    return _rebuild_metadata(None if bag.is_file() else bag, path, report)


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
        for m in sorted((m for m in messages if m.channel_id in cid), key=lambda m: m.log_time):
            w.add_message(cid[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()
        os.fsync(f.fileno())


def _rebuild_metadata(bag_dir: Path | None, path: Path, report: dict) -> dict:
    """metadata.yaml (in ``bag_dir``; none for a single file) from a complete MCAP: channels,
    schemas, statistics and its rosbag2 record."""
    with McapFile(path) as f:
        facts = file_facts(f)
    topics = [dict(t["topic_metadata"], message_count=t["message_count"]) for t in facts["topics"]]
    report.update(message_count=facts["count"], topics={t["name"]: t["message_count"] for t in topics})
    if bag_dir is None:
        return report
    custom = dict(facts["custom_data"] or {})
    custom["dualarm.repaired"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    empty = facts["count"] == 0
    md = bag_metadata(path.name, topics, None if empty else facts["start"], None if empty else facts["end"], custom,
                      facts["ros_distro"] or None)
    write_metadata_yaml(bag_dir, md)
    return report
