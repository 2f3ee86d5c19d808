"""The loop's DDS transport: UDP on loopback, no shared memory, so no observer can stall it.

Under ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` rmw_fastrtps (Jazzy) gives every
participant a shared-memory transport next to UDP, and Fast DDS then sends to same-host
readers through shared memory. When such a reader dies or is stopped (a recorder
SIGKILLed, a ``topic echo`` suspended with Ctrl-Z), Fast DDS's port watchdog marks its
port bad after 1 s, and the next send to it reopens the port *inside* ``publish``,
waiting 2 s on the port's named mutex: the plant stops for 2 s at a time, again and
again, until the reader's participant times out (measured: MSE 0.15 m² instead of 3e-10
after a SIGKILLed recorder; the same path makes ``destroy_node`` hang at teardown). UDP
has no such wait: a datagram to a dead or full socket is dropped, never waited for.

So the loop's processes (plant, controller, reference; not the observers) replace
rmw's LOCALHOST set-up with a Fast DDS profile that is the same minus shared memory,
and stricter: one UDPv4 transport bound to 127.0.0.1 only (rmw's LOCALHOST binds its
UDP sockets on every interface), discovery by unicast to 127.0.0.1 (the same initial
peers and ``maxInitialPeersRange`` of 32 as rmw's LOCALHOST), no multicast at all. The
graph is unchanged for every other process: a tool under LOCALHOST (ours, or the real
``ros2 topic echo``) discovers the loop's nodes and receives from them over UDP.

run_all's sim clock (the lockstep) sets ``DUALARM_TRANSPORT=middleware`` for its children:
the lockstep runs at the pace of its slowest path anyway, and its recording must be
complete, which shared memory gives a busy observer and UDP on a loaded machine did not
(the recorder lost 76 of 10,000 ``/clock`` messages, a topic kept one deep).

With ``SUBNET`` the loop's processes keep Fast DDS's built-in transports minus shared
memory (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``). ``DUALARM_TRANSPORT=middleware`` leaves
everything to the middleware (shared memory included), as does a Fast DDS profile of
the user's own (``FASTRTPS_DEFAULT_PROFILES_FILE``) or another RMW implementation.
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

#: ``DUALARM_TRANSPORT``: ``udp`` (default) or ``middleware``.
TRANSPORT_ENV = "DUALARM_TRANSPORT"
MODES = ("udp", "middleware")

#: Shared by both profiles below: how long a new participant announces itself (80 times
#: 50 ms apart, 4 s, instead of Fast DDS's 5 times 0.1 s) ...
_ANNOUNCEMENTS = """\
            <initialAnnouncements><count>80</count><period><sec>0</sec><nanosec>50000000</nanosec></period></initialAnnouncements>
"""

#: ... and a 50 ms heartbeat for every writer (Fast DDS: 3 s).
_WRITER_HEARTBEAT = """\
    <data_writer profile_name="dualarm_stream_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
"""

#: The Fast DDS profile used in place of rmw's LOCALHOST set-up.
LOOPBACK_UDP_PROFILE = """\
<?xml version="1.0" encoding="UTF-8" ?>
<!-- dualarm: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST without shared memory
     (dualarm_ros/runtime/transport.py says why). Everything on 127.0.0.1, no multicast. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>dualarm_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="dualarm_udp_loopback" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>dualarm_udp_loopback</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <!-- 80 announcements 50 ms apart (4 s), not Fast DDS's 5 x 0.1 s: DISCOVERY_PROFILE -->
{announcements}          </discovery_config>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
{writer}  </profiles>
</dds>
""".format(announcements=_ANNOUNCEMENTS, writer=_WRITER_HEARTBEAT)


#: The profile every other dualarm process gets (run_all's monitor and children on the sim
#: clock, the recorder, the topic tool), unless the user has one: it changes the writers'
#: heartbeat to 50 ms (as in the loop's profile) and how long a new participant announces itself, 80 times 50 ms apart (4 s) instead of Fast DDS's 5
#: times 0.1 s. A participant that came up after another had finished its 0.5 s of
#: announcements was often not discovered by it until the next periodic announcement (3 s
#: later), in some runs not for 8 s. Measured with two processes started 1.5 s apart (6
#: pairs each): Fast DDS's defaults matched after 0.01 s in 4 pairs and not within 5.5 s in
#: 2; 4 s of announcements after 0.005-0.006 s in all 6.
DISCOVERY_PROFILE = """\
<?xml version="1.0" encoding="UTF-8" ?>
<!-- dualarm: longer initial discovery announcements, nothing else
     (dualarm_ros/runtime/transport.py says why). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="dualarm_discovery" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
{announcements}          </discovery_config>
        </builtin>
      </rtps>
    </participant>
    <!-- 50 ms heartbeats (Fast DDS: 3 s), so a sample a busy reader missed is repaired while
         the writer's 300-deep history still holds it. -->
{writer}  </profiles>
</dds>
""".format(announcements=_ANNOUNCEMENTS, writer=_WRITER_HEARTBEAT)


class TransportError(ValueError):
    """``DUALARM_TRANSPORT`` holds a value that is not one of :data:`MODES`."""


def loop_transport(env=None) -> dict:
    """The environment entries that give this process the loop's transport (empty: none).

    >>> loop_transport({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}
    >>> loop_transport({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "DUALARM_TRANSPORT": "middleware"})
    {}
    >>> sorted(loop_transport({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}))
    ['DUALARM_DISCOVERY_RANGE', 'FASTRTPS_DEFAULT_PROFILES_FILE', 'ROS_AUTOMATIC_DISCOVERY_RANGE']
    """
    env = os.environ if env is None else env
    mode = env.get(TRANSPORT_ENV, "udp") or "udp"
    if mode not in MODES:
        raise TransportError(f"{TRANSPORT_ENV} = {mode!r} is not allowed: one of {', '.join(MODES)}")
    if mode == "middleware" or env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") != "rmw_fastrtps_cpp":
        return {}
    if _users_profile(env):
        return {}
    rng = (env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") or "").upper()
    if rng == "LOCALHOST" and not env.get("ROS_STATIC_PEERS"):
        return {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT",
                "FASTRTPS_DEFAULT_PROFILES_FILE": str(profile_file()),
                "DUALARM_DISCOVERY_RANGE": "LOCALHOST"}
    if rng == "SUBNET" and not env.get("FASTDDS_BUILTIN_TRANSPORTS"):
        return {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
    return {}


def _users_profile(env) -> bool:
    """Whether the user set a Fast DDS profile of their own (ours live in :func:`private_dir`)."""
    mine = str(private_dir(create=False))
    return any(env.get(k) and not env[k].startswith(mine + os.sep)
               for k in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"))


def discovery_profile(env=None) -> dict:
    """The environment entry for :data:`DISCOVERY_PROFILE` (empty when the user has a
    profile, or another RMW)."""
    env = os.environ if env is None else env
    if _users_profile(env) or env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") != "rmw_fastrtps_cpp":
        return {}
    return {"FASTRTPS_DEFAULT_PROFILES_FILE": str(profile_file("fastdds_discovery.xml", DISCOVERY_PROFILE))}


def apply_loop_transport() -> str:
    """Set this process's environment for the loop's transport, before ``rclpy.init``.

    Returns a short description for the start-up log ("" when the middleware's own
    set-up is kept).
    """
    extra = loop_transport()
    os.environ.update(extra)
    if "FASTRTPS_DEFAULT_PROFILES_FILE" in extra:
        return "UDPv4 on 127.0.0.1 only, no shared memory"
    if extra:
        return "UDPv4, no shared memory"
    return ""


def private_dir(create: bool = True) -> Path:
    """``$TMPDIR/dualarm-<uid>``, this user's own (checked: see :func:`profile_file`)."""
    d = Path(tempfile.gettempdir()) / f"dualarm-{os.getuid()}"
    if create:
        try:
            d.mkdir(mode=0o700)
        except FileExistsError:
            pass
        st = os.lstat(d)  # not stat(): a symlink planted in its place is refused, not followed
        if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o077:
            # Someone else's directory (or one others can write) could swap the profile.
            kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a directory"
            raise TransportError(f"{d} is not a private directory of this user (owner uid {st.st_uid}, "
                                 f"mode {st.st_mode & 0o777:o}, {kind}); remove it or set {TRANSPORT_ENV}=middleware")
    return d


def profile_file(name: str = "fastdds_loopback_udp.xml", text: str = LOOPBACK_UDP_PROFILE) -> Path:
    """``text`` as the file ``name`` in :func:`private_dir` (written once, replaced atomically)."""
    d = private_dir()
    path = d / name
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
        with os.fdopen(fd) as f:
            if f.read() == text:
                return path
    except OSError:
        pass
    tmp = d / f".{name}.{os.getpid()}"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)
    return path
