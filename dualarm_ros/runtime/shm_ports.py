"""Fast DDS shared-memory ports left half-made by a process that died making them.

A participant with Fast DDS's shared-memory transport opens its ports as files in
``/dev/shm`` (``fastrtps_port<N>``), and every participant on the host opens the same
low-numbered ones, whatever its ROS domain. Fast DDS 2.14 (Jazzy) creates such a file,
then sizes it; a process killed between the two (a launcher stopped during its start-up,
a SIGKILL) leaves it empty, and from then on every participant that opens that port waits
for it to be sized, for ever: the process hangs in ``rcl_node_init`` with nothing said.
Seen here: one empty ``fastrtps_port7001``, and every second node started after it on the
host hung, in any domain, until the file was removed. ``fastdds shm clean`` does not
remove it (it looks only at ports that have a lock file, and this one has none).

:func:`remove_half_made_ports` removes those files and nothing else: empty, made more
than :data:`MIN_AGE_S` ago (Fast DDS sizes a port microseconds after making it), and
with no live owner (its ``_el`` lock file, if there is one, not locked). Every process of
ours calls it before ``rclpy.init``; the port's named mutex needs nothing, as Fast DDS
replaces one that stays locked.
"""

from __future__ import annotations

import fcntl
import os
import re
import time
from pathlib import Path

#: Where Fast DDS keeps its shared-memory files on Linux (boost.interprocess's place).
SHM_DIR = Path("/dev/shm")

#: A port file younger than this may be one a live process is making.
MIN_AGE_S = 5.0

_PORT_FILE = re.compile(r"fastrtps_port\d{1,5}")


def _locked(path: Path) -> bool:
    """Whether a live process holds ``path`` (Fast DDS flocks a port's ``_el`` file)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False  # no lock file: no owner
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def remove_half_made_ports(shm_dir: Path = SHM_DIR, now: float | None = None) -> list[Path]:
    """Remove the empty, ownerless Fast DDS port files in ``shm_dir``; return those removed.

    Never raises: a directory that is not there, a file another user owns or one that went
    away meanwhile is left as it is.
    """
    try:
        names = os.listdir(shm_dir)
    except OSError:
        return []
    now = time.time() if now is None else now
    removed = []
    for name in names:
        if not _PORT_FILE.fullmatch(name):
            continue
        path = Path(shm_dir) / name
        try:
            st = path.stat()
            if st.st_size != 0 or now - st.st_mtime < MIN_AGE_S or _locked(path.with_name(name + "_el")):
                continue
            path.unlink()
        except OSError:
            continue
        removed.append(path)
    return removed


def clear_before_init(who: str) -> None:
    """:func:`remove_half_made_ports`, what it removed said in one line on stderr: call
    before ``rclpy.init``."""
    import sys

    removed = remove_half_made_ports()
    if removed:
        print(f"[{who}] removed {len(removed)} Fast DDS shared-memory port(s) left empty by a process that "
              f"died making them (every participant opening one would hang): {', '.join(map(str, removed))}",
              file=sys.stderr)
