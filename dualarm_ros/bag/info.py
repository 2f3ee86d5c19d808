"""``info BAG``: what a bag holds, in the layout of Jazzy's ``ros2 bag info``.

The text is rosbag2 0.26's ``format_bag_meta_data`` (``rosbag2_py/format_bag_metadata.cpp``)
character for character::

    <empty line>
    Files:             bag_0.mcap
    Bag size:          607.6 KiB
    Storage id:        mcap
    ROS Distro:        jazzy
    Duration:          1.000000000s
    Start:             Jan  1 1970 00:00:00.000000000 (0.000000000)
    End:               Jan  1 1970 00:00:01.000000000 (1.000000000)
    Messages:          8407
    Topic information: Topic: /arm1/wrench | Type: geometry_msgs/msg/WrenchStamped | Count: 1001 | Serialization Format: cdr
                       Topic: ...
    Service:           0
    Service information:

The times are local (``TZ``), the sizes binary (B, KiB, MiB, ...; one decimal above
bytes), the bag size that of every file in the bag directory, ``metadata.yaml`` included.
Topics are listed in the metadata's order; service-event topics (``.../_service_event``
of a ``.../srv/..._Event`` type) are counted under ``Service``, not ``Messages``.

Where the facts come from, as rosbag2 reads them: ``BAG/metadata.yaml``; for an MCAP
file given directly, its summary (statistics, channels, schemas, the ``rosbag2`` metadata
record). Beyond rosbag2, a bag directory without ``metadata.yaml`` is read from its MCAP
summaries (a note on stderr says so). Whatever cannot be read
(:mod:`dualarm_sim.recordings`: a malformed ``metadata.yaml``, a file listed outside the
bag, an MCAP file without its summary, which names ``python -m dualarm_ros.record
--repair``) is refused with one line; the CLI exits 2.

``-v`` adds the request and response counts of each recorded service, as Jazzy does;
``--qos`` (not in rosbag2) adds each topic's offered QoS profiles below its line;
``--verify`` (not in rosbag2) reads every chunk and checks every CRC, and adds a line per file.
"""

from __future__ import annotations

import argparse
import struct
import sys
import time
from pathlib import Path

from dualarm_sim.recordings.container import verify
from dualarm_sim.recordings.errors import BagError
from dualarm_sim.recordings.paths import locate
from dualarm_sim.recordings.reader import bag_metadata, parse_qos_string, raw_messages

from .metadata import INFINITE

HELP = "Print what a bag holds: files, size, duration, messages and topics (as ros2 bag info)"

#: The examples at the end of ``--help``.
EXAMPLES = [
    "dualarm-bag info out/bag",
    "dualarm-bag info out/bag --qos",
    "dualarm-bag info out/bag/bag_0.mcap -t",
]

#: The column the values start at: the longest label (``Topic information: ``).
INDENT = 19
_UNITS = ("B", "KiB", "MiB", "GiB", "TiB")
_INFINITE_NS = INFINITE[0] * 1_000_000_000 + INFINITE[1]
#: ``rcl`` service introspection: an event topic ends with this, its type ``.../srv/X_Event``.
SERVICE_EVENT_SUFFIX = "/_service_event"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag_path", metavar="BAG", type=Path,
                        help="a bag directory (with metadata.yaml) or one .mcap file")
    parser.add_argument("-s", "--storage", choices=["mcap"], default=None,
                        help="storage of the bag; only mcap files are opened (default: detected)")
    parser.add_argument("-t", "--topic-name", action="store_true",
                        help="print only the topic names, one a line")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="print the request and response counts of each recorded service")
    parser.add_argument("--qos", action="store_true",
                        help="print each topic's offered QoS profiles below it (not in ros2 bag info)")
    parser.add_argument("--verify", action="store_true",
                        help="read every chunk of the bag and check its CRC, the data section's and the "
                             "summary's, and the message counts (not in ros2 bag info)")


# ----------------------------------------------------------------------- text
def format_file_size(size: int) -> str:
    """rosbag2's ``format_file_size``: binary units, one decimal above bytes.

    >>> format_file_size(1000), format_file_size(1024), format_file_size(1258291)
    ('1000 B', '1.0 KiB', '1.2 MiB')
    """
    value, index = float(size), 0
    while value >= 1024 and index < len(_UNITS) - 1:
        value /= 1024
        index += 1
    return f"{value:.{0 if index == 0 else 1}f} {_UNITS[index]}"


def format_seconds(ns: int) -> str:
    """``time_in_sec`` of rosbag2's ``format_duration``: whole seconds, nine decimals.

    >>> format_seconds(2_000_000_000), format_seconds(1_700_000_000_123_456_789)
    ('2.000000000', '1700000000.123456789')
    """
    sec = int(ns / 1_000_000_000) if ns < 0 else ns // 1_000_000_000  # truncated, as duration_cast
    return f"{sec}.{abs(ns - sec * 1_000_000_000):09d}"


def format_time_point(ns: int) -> str:
    """``Mon dd yyyy HH:MM:SS.nnnnnnnnn (sec.nnnnnnnnn)`` in local time, as rosbag2.

    ``%e`` pads the day with a space: ``Jan  1 1970``.
    """
    sec = int(ns / 1_000_000_000) if ns < 0 else ns // 1_000_000_000
    frac = f"{abs(ns - sec * 1_000_000_000):09d}"
    t = time.localtime(sec)
    return f"{time.strftime('%b %e %Y', t)} {time.strftime('%H:%M:%S', t)}.{frac} ({format_seconds(ns)})"


def is_service_event_topic(name: str, type_name: str) -> bool:
    """rosbag2_cpp's ``is_service_event_topic``.

    >>> is_service_event_topic("/add/_service_event", "example_interfaces/srv/AddTwoInts_Event")
    True
    >>> is_service_event_topic("/add/_service_event", "std_msgs/msg/String")
    False
    """
    return (len(name) > len(SERVICE_EVENT_SUFFIX) and name.endswith(SERVICE_EVENT_SUFFIX)
            and len(type_name) > len("_Event") and "/srv/" in type_name and type_name.endswith("_Event"))


def _service(topic: dict) -> tuple[str, str]:
    """(service name, service type) of a service-event topic."""
    tm = topic["topic_metadata"]
    return tm["name"][:-len(SERVICE_EVENT_SUFFIX)], tm["type"][:-len("_Event")]


def _qos_line(p: dict) -> str:
    """One offered QoS profile on one line; the times only when finite."""
    parts = [f"reliability {p.get('reliability')}", f"durability {p.get('durability')}",
             f"history {p.get('history')} (depth {p.get('depth')})"]
    for key, label in (("deadline", "deadline"), ("lifespan", "lifespan"),
                       ("liveliness_lease_duration", "liveliness lease")):
        t = p.get(key) if isinstance(p.get(key), dict) else {}
        sec, nsec = t.get("sec", INFINITE[0]), t.get("nsec", INFINITE[1])
        if not (isinstance(sec, int) and isinstance(nsec, int)):
            continue
        ns = sec * 1_000_000_000 + nsec
        if ns < _INFINITE_NS:
            parts.append(f"{label} {format_seconds(ns)}s")
    if p.get("liveliness") not in (None, "automatic", "system_default"):
        parts.append(f"liveliness {p['liveliness']}")
    return "Offered QoS: " + " | ".join(parts)


def _topic_lines(md: dict, qos: bool) -> list[str]:
    lines = []
    for t in md["topics_with_message_count"]:
        tm = t["topic_metadata"]
        if is_service_event_topic(tm["name"], tm["type"]):
            continue
        lines.append(f"Topic: {tm['name']} | Type: {tm['type']} | Count: {t['message_count']} | "
                     f"Serialization Format: {tm['serialization_format']}")
        if qos:
            profiles = tm.get("offered_qos_profiles") or []
            if isinstance(profiles, str):  # metadata versions 4 to 8 hold the YAML as a string
                profiles = parse_qos_string(profiles)
            profiles = [p for p in profiles if isinstance(p, dict)] if isinstance(profiles, list) else []
            lines += ["  " + _qos_line(p) for p in profiles] or ["  Offered QoS: none recorded"]
    return lines


def _block(label: str, lines: list[str], indent: int) -> str:
    """``label`` then the first line, the others indented under it; a bare newline for none."""
    if not lines:
        return label + "\n"
    return label + lines[0] + "\n" + "".join(" " * indent + line + "\n" for line in lines[1:])


def format_bag_metadata(md: dict, only_topic: bool = False, qos: bool = False) -> str:
    """rosbag2 0.26's ``format_bag_meta_data`` of a bag's metadata (see the module docstring).

    Parameters
    ----------
    md : dict
        ``rosbag2_bagfile_information`` (the keys of ``metadata.yaml``) and ``bag_size`` (bytes).
    only_topic : bool
        Leave out the two service lines (``-v`` prints its own).
    qos : bool
        Each topic's offered QoS profiles below its line (not in rosbag2).
    """
    start = int(md["starting_time"]["nanoseconds_since_epoch"])
    duration = int(md["duration"]["nanoseconds"])
    services = [t for t in md["topics_with_message_count"]
                if is_service_event_topic(t["topic_metadata"]["name"], t["topic_metadata"]["type"])]
    service_count = sum(int(t["message_count"]) for t in services)
    text = ("\n" + _block("Files:             ", [str(p) for p in md.get("relative_file_paths") or []], INDENT)
            + f"Bag size:          {format_file_size(md['bag_size'])}\n"
            + f"Storage id:        {md['storage_identifier']}\n"
            + f"ROS Distro:        {md.get('ros_distro') or 'unknown'}\n"
            + f"Duration:          {format_seconds(duration)}s\n"
            + f"Start:             {format_time_point(start)}\n"
            + f"End:               {format_time_point(start + duration)}\n"
            + f"Messages:          {int(md['message_count']) - service_count}\n"
            + _block("Topic information: ", _topic_lines(md, qos), INDENT))
    if not only_topic:
        text += f"Service:           {len(services)}\n" + "Service information: "
        if services:
            text += _block("", [f"Service: {name} | Type: {type_} | Event Count: {t['message_count']} | "
                                f"Serialization Format: {t['topic_metadata']['serialization_format']}"
                                for t in services for name, type_ in [_service(t)]], INDENT + 2)
    return text


def format_service_info(services: list[dict]) -> str:
    """rosbag2 0.26's ``format_service_info`` (``-v``): request and response counts."""
    label = "Service information: "
    return f"Service:           {len(services)}\n" + label + (_block("", [
        f"Service: {s['name']} | Type: {s['type']} | Request Count: {s['request_count']} | "
        f"Response Count: {s['response_count']} | Serialization Format: {s['serialization_format']}"
        for s in services], len(label)) if services else "")


# ----------------------------------------------------------------- the facts
def directory_size(bag_dir: Path) -> int:
    """``rcutils_calculate_directory_size``: the bytes of the files directly in ``bag_dir``."""
    return sum(p.stat().st_size for p in Path(bag_dir).iterdir() if p.is_file())


def load_metadata(bag_path) -> tuple[dict, list[str]]:
    """The metadata ``info`` prints (with ``bag_size``) and notes on where it came from.

    Raises
    ------
    BagError
        No bag there, or one that cannot be read as it is (:mod:`dualarm_sim.recordings`):
        only an MCAP file without its summary names ``record --repair``.
    """
    bag = locate(bag_path)
    md = bag_metadata(bag)
    size = bag.path.stat().st_size if bag.single_file else directory_size(bag.directory)
    return dict(md, bag_size=size), [bag.note] if bag.note else []


# ------------------------------------------------------------------ services (-v)
def _event(cdr: bytes, topic: str) -> tuple[int, bytes, int]:
    """(event_type, client_gid, sequence_number) of a ``service_msgs/msg/ServiceEventInfo``
    at the start of a CDR message: uint8, Time (8 bytes at 4), char[16] at 12, int64 at 32."""
    if len(cdr) < 4 + 40:
        raise BagError(f"a service event on {topic} is {len(cdr)} bytes, shorter than its ServiceEventInfo")
    order = "<" if cdr[1] & 1 else ">"
    body = cdr[4:]
    return body[0], bytes(body[12:28]), struct.unpack_from(order + "q", body, 32)[0]


def read_service_info(bag_path, md: dict) -> list[dict]:
    """Per recorded service: distinct requests and responses over all clients (``Info::read_service_info``)."""
    topics = [t["topic_metadata"] for t in md["topics_with_message_count"]
              if is_service_event_topic(t["topic_metadata"]["name"], t["topic_metadata"]["type"])]
    if not topics:
        return []
    seen = {tm["name"]: (set(), set()) for tm in topics}
    for topic, _type, _log, _pub, _seq, data in raw_messages(bag_path, list(seen)):
        kind, gid, seq = _event(data, topic)
        seen[topic][0 if kind < 2 else 1].add((gid, seq))
    return [{"name": tm["name"][:-len(SERVICE_EVENT_SUFFIX)], "type": tm["type"][:-len("_Event")],
             "serialization_format": tm["serialization_format"],
             "request_count": len(seen[tm["name"]][0]), "response_count": len(seen[tm["name"]][1])}
            for tm in topics]


def verify_lines(bag_path) -> list[str]:
    """``--verify``: every MCAP file of the bag read whole, every chunk decompressed and its CRC
    checked (:func:`dualarm_sim.recordings.container.verify`); a line per file. BagError at the first fault."""
    bag = locate(bag_path)
    lines = []
    for f in bag.files:
        v = verify(f)
        lines.append(f"Verified:          {f.name}: {v['chunks']} chunks, {v['messages']} messages, every CRC matches")
    return lines


def main(args: argparse.Namespace) -> int:
    if args.topic_name and args.verbose:
        print("Warning! You have set both the '-t' and '-v' parameters. The '-t' parameter "
              "will be ignored.")
    md, notes = load_metadata(args.bag_path)
    for note in notes:
        print(f"info: {note}", file=sys.stderr)
    if args.verbose:
        text = (format_bag_metadata(md, only_topic=True, qos=args.qos)
                + format_service_info(read_service_info(args.bag_path, md)) + "\n")
    elif args.topic_name:
        text = "".join(t["topic_metadata"]["name"] + "\n" for t in md["topics_with_message_count"]
                       if not is_service_event_topic(t["topic_metadata"]["name"], t["topic_metadata"]["type"]))
    else:
        text = format_bag_metadata(md, qos=args.qos) + "\n"
    if args.verify:
        text += "".join(line + "\n" for line in verify_lines(args.bag_path))
    sys.stdout.write(text)
    return 0
