"""Fast DDS shared-memory ports left empty by a process that died making them.

Such a file makes every participant that opens it hang in ``rcl_node_init`` (Fast DDS
2.14 waits for it to be sized); :func:`remove_half_made_ports` removes it before our
processes start. These tests use a directory of their own, never the host's /dev/shm,
and a real lock held by another process for a port with a live owner.
"""

import os
import subprocess
import sys
import time

from dualarm_ros.runtime.shm_ports import MIN_AGE_S, remove_half_made_ports

OLD = time.time() - 10 * MIN_AGE_S


def _make(path, size=0, mtime=OLD):
    path.write_bytes(b"\0" * size)
    os.utime(path, (mtime, mtime))
    return path


def test_only_an_empty_old_ownerless_port_goes(tmp_path):
    half_made = _make(tmp_path / "fastrtps_port7001")
    sized = _make(tmp_path / "fastrtps_port7000", size=52400)       # a port in use, or a whole zombie
    young = _make(tmp_path / "fastrtps_port7002", mtime=time.time())  # being made right now
    others = [_make(tmp_path / n) for n in ("fastrtps_port7001_el", "sem.fastrtps_port7001_mutex",
                                              "fastrtps_af06e6305fa874b9", "fastrtps_port7003x", "other")]
    assert remove_half_made_ports(tmp_path) == [half_made]
    assert not half_made.exists()
    assert sized.exists() and young.exists() and all(p.exists() for p in others)
    assert remove_half_made_ports(tmp_path) == []  # nothing more to do


def test_a_port_whose_lock_a_live_process_holds_stays(tmp_path):
    port = _make(tmp_path / "fastrtps_port7004")
    lock = _make(tmp_path / "fastrtps_port7004_el")
    holder = subprocess.Popen([sys.executable, "-c", (
        "import fcntl, sys; f = open(sys.argv[1]); fcntl.flock(f, fcntl.LOCK_EX); print('held', flush=True); "
        "sys.stdin.read()"), str(lock)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert remove_half_made_ports(tmp_path) == [] and port.exists()
    finally:
        holder.stdin.close()
        holder.wait(timeout=60)
    assert remove_half_made_ports(tmp_path) == [port] and not port.exists()  # its owner is gone


def test_a_directory_that_is_not_there_is_nothing_to_do(tmp_path):
    assert remove_half_made_ports(tmp_path / "absent") == []
