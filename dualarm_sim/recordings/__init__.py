"""Recordings read without ROS: rosbag2 MCAP bags, from the path a user gives to the arrays
a tool analyses. Every command that reads a bag (analyze, compare, replay, animate,
``bag info``, ``bag play``, ``record --repair``) stands on this package:

- :mod:`.errors`: :class:`BagError` and its kinds, each one line for the user;
- :mod:`.paths`: a bag is a directory or one ``.mcap`` file (:func:`locate`);
- :mod:`.metadata`: ``metadata.yaml`` read and checked, run_all's record of the run;
- :mod:`.records`: MCAP's records, each field read with its length checked;
- :mod:`.container`: the MCAP file, every length checked (:func:`verify`, :func:`salvage`);
- :mod:`.cdr`: ``ros2msg`` definitions and CDR, decoded with every count bounded;
- :mod:`.reader`: messages raw or decoded, and a whole bag as a :class:`Recording`;
- :mod:`.streams`: a recording on the control ticks, and its
  :class:`~dualarm_sim.analysis.run_arrays.RunArrays`;
- :mod:`.scenario`: the scenario a recording ran, in one order of precedence.
"""

from dualarm_sim.recordings.container import has_summary, salvage, verify
from dualarm_sim.recordings.errors import BadMetadata, BadSchema, BagError, CorruptBag, IncompleteBag, NoSuchBag, NotABag
from dualarm_sim.recordings.paths import BagFiles, locate
from dualarm_sim.recordings.reader import Recording, bag_metadata, bag_topics, decoded_messages, raw_messages, read_recording
from dualarm_sim.recordings.scenario import RecordedScenario, recorded_scenario
from dualarm_sim.recordings.streams import Streams, run_arrays, streams

__all__ = ["BadMetadata", "BadSchema", "BagError", "BagFiles", "CorruptBag", "IncompleteBag", "NoSuchBag", "NotABag",
           "RecordedScenario", "Recording", "Streams", "bag_metadata", "bag_topics", "decoded_messages", "has_summary",
           "locate", "raw_messages", "read_recording", "recorded_scenario", "run_arrays", "salvage", "streams",
           "verify"]
