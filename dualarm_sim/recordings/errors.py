"""The one error family of recordings: every failure to find, read, write or repair a bag.

Each message is one line for the user: the file (or directory) first, then what is wrong
with it, and, where there is one, what to do. A command that reads a bag catches
:class:`BagError`, prints the line and exits 2.
"""

from __future__ import annotations

from dualarm_sim.errors import DualarmError

#: What a user types to make a killed recorder's bag readable again.
REPAIR = "python -m dualarm_ros.record --repair"


class BagError(DualarmError):
    """A bag could not be found, read, written or repaired; the message names path and reason."""


class NoSuchBag(BagError):
    """Nothing at the path given."""


class NotABag(BagError):
    """Something is there, but neither a bag directory nor an MCAP file."""


class IncompleteBag(BagError):
    """An MCAP file that ends without its summary (a recorder killed, a copy cut short); the
    message names :data:`REPAIR`."""


class CorruptBag(BagError):
    """An MCAP file whose records cannot be read: a bad chunk, CRC, compression or index."""


class BadMetadata(BagError):
    """A ``metadata.yaml`` that is not rosbag2 metadata, or lists files outside the bag."""


class BadSchema(BagError):
    """A message definition this reader refuses (foreign encoding, recursive, unbounded), or a
    message that does not match its definition."""


def incomplete(path, bag_dir) -> IncompleteBag:
    """The error for ``path``, an MCAP without its summary, in the bag ``bag_dir``."""
    return IncompleteBag(f"{path} ends without its MCAP summary (a recording that was killed, or a copy cut "
                         f"short); `{REPAIR} {bag_dir}` makes it readable")
