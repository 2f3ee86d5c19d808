"""rosbag2-compatible MCAP bags: the layout ``ros2 bag record -s mcap`` (Jazzy) writes.

A bag is a directory ``DIR`` holding ``DIR/<basename>_0.mcap`` and ``DIR/metadata.yaml``
(version 9). This package writes and repairs such bags, and holds the ``info`` and
``play`` verbs; reading one is :mod:`dualarm_sim.recordings` (ROS-free, shared with the
library's tools), whose :class:`~dualarm_sim.recordings.errors.BagError` every failure
here raises too. No module here holds a ROS node (rclpy-free, apart from the optional type
lookup in :func:`share_directory`):

- :mod:`.definitions`: the ``ros2msg`` schema text of a message type;
- :mod:`.metadata`: ``metadata.yaml``, the ``serialized_metadata`` record and the QoS strings;
- :mod:`.compression`: the chunk compression names;
- :mod:`.mcap_writer`: the MCAP file itself, messages packed into chunks with ``struct``;
- :mod:`.writer`: :class:`BagWriter` and the start-up checks (:func:`preflight`);
- :mod:`.repair`: a bag whose recorder was killed made readable again.
"""

from dualarm_sim.recordings.errors import BagError

from .compression import COMPRESSION, chunk_compression, compression_type
from .definitions import message_definition, share_directory
from .metadata import INFINITE, METADATA_VERSION, bag_metadata, dump_yaml, qos_node, qos_string, write_metadata_yaml
from .repair import repair
from .writer import CHUNK_BYTES, MIN_FREE_BYTES, BagWriter, preflight

__all__ = ["CHUNK_BYTES", "COMPRESSION", "INFINITE", "METADATA_VERSION", "MIN_FREE_BYTES", "BagError", "BagWriter",
           "bag_metadata", "chunk_compression", "compression_type", "dump_yaml", "message_definition",
           "preflight", "qos_node", "qos_string", "repair", "share_directory", "write_metadata_yaml"]
