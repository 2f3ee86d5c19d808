"""The bag writer: one rosbag2 MCAP file and its ``metadata.yaml``.

As ``ros2 bag record -s mcap`` (Jazzy) writes it (rosbag2_storage_mcap ``mcap_storage.cpp``,
rosbag2_cpp ``sequential_writer.cpp``): MCAP profile ``ros2``; one schema per type,
encoding ``ros2msg`` (:func:`~dualarm_ros.bag.definitions.message_definition`); one
channel per topic, message encoding ``cdr``, channel metadata ``offered_qos_profiles`` and
``topic_type_hash`` (``RIHS01_...``); a metadata record ``rosbag2`` with key
``serialized_metadata``, written when the bag opens and again when it closes.

Unlike rosbag2's default (uncompressed, unchunked CRCs) the MCAP is chunked and
compressed, and each message's ``sequence`` holds the publisher's DDS sequence number
(rosbag2 Jazzy writes 0 there), so gaps in a recording are visible.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from dualarm_sim.recordings.errors import BagError

from .compression import chunk_compression, compression_type
from .definitions import message_definition
from .mcap_writer import McapWriter
from .metadata import bag_metadata, qos_string, serialized_metadata, write_metadata_yaml

#: Below this much free space in the bag's file system the recorder refuses to start.
MIN_FREE_BYTES = 200 * 1024 * 1024
#: Uncompressed bytes per MCAP chunk; a chunk is also closed every ``flush_interval``.
CHUNK_BYTES = 1024 * 1024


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
    ``close`` writes the MCAP summary and ``metadata.yaml``. ``compression`` is a name of
    :data:`~dualarm_ros.bag.compression.COMPRESSION`.
    """

    def __init__(self, bag_dir, compression: str = "zstd", chunk_bytes: int = CHUNK_BYTES,
                 min_free_bytes: int = MIN_FREE_BYTES, custom_data: dict | None = None):
        compression_type(compression)  # a bad name fails before the directory exists
        self.dir = preflight(bag_dir, min_free_bytes)
        self.file_name = f"{self.dir.name}_0.mcap"
        self.path = self.dir / self.file_name
        self.custom_data = dict(custom_data or {})
        self.chunk_bytes = chunk_bytes
        try:
            self._file = open(self.path, "xb", buffering=1 << 16)
        except OSError as err:
            raise BagError(f"cannot create {self.path}: {err.strerror or err}") from None
        self._w = McapWriter(self._file, compression=chunk_compression(compression), chunk_bytes=chunk_bytes)
        self._w.start(profile="ros2", library="dualarm_ros.bag")
        self.schemas: dict[str, int] = {}
        self.topics: dict[int, dict] = {}  # channel id -> topic dict (message_count set by metadata())
        self.closed = False
        # As rosbag2's SequentialWriter::open: the initial metadata, in the data section.
        self._w.add_metadata("rosbag2", {"serialized_metadata": serialized_metadata(self.metadata())})
        self._w.flush()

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
        self._w.add_messages(((channel_id, log_ns, publish_ns, sequence & 0xFFFFFFFF, data),))

    def write_batch(self, batch) -> None:
        """Write ``(channel_id, log_ns, publish_ns, sequence, data)`` messages in order, each
        ``sequence`` within uint32 (the recorder's hot path: no per-message call)."""
        self._w.add_messages(batch)

    def flush(self) -> None:
        """Close the open chunk (compressed, indexed) and push it to the file."""
        self._w.flush()

    def metadata(self) -> dict:
        counts, start_ns, end_ns = self._w.statistics()
        for cid, topic in self.topics.items():
            topic["message_count"] = counts.get(cid, 0)
        return bag_metadata(self.file_name, list(self.topics.values()), start_ns, end_ns, self.custom_data)

    def close(self) -> dict:
        """Finish the MCAP (summary, footer) and write metadata.yaml; returns the metadata."""
        if self.closed:
            return self.metadata()
        self.closed = True
        md = self.metadata()
        try:
            self._w.add_metadata("rosbag2", {"serialized_metadata": serialized_metadata(md)})
            self._w.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
        except OSError as err:
            raise BagError(f"cannot finish {self.path}: {err.strerror or err}") from None
        write_metadata_yaml(self.dir, md)
        return md
