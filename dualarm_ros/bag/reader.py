"""Reading a bag: its MCAP files, its messages in log-time order, whether a file is complete."""

from __future__ import annotations

from pathlib import Path

from .errors import BagError
from .metadata import read_metadata_yaml


def mcap_files(bag_dir) -> list[Path]:
    """The bag's MCAP files: those ``metadata.yaml`` lists, else every ``*.mcap`` in it."""
    bag_dir = Path(bag_dir)
    if (bag_dir / "metadata.yaml").exists():
        return [bag_dir / p for p in read_metadata_yaml(bag_dir)["relative_file_paths"]]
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
