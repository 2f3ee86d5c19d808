"""The kernel's tracer for :mod:`.late_ticks`, and the run's processes found by ``/proc``.

:class:`Tracer` sets ftrace (``/sys/kernel/tracing``) up for the scheduler's switches and
wake-ups and the timers' starts and expiries, on the monotonic trace clock, dumps the trace
and restores every setting it found. :func:`wait_for_plant` and :func:`threads_of` name
run_all's children and their threads, so the trace's task ids can be given an owner.
"""

from __future__ import annotations

import os
import re
import subprocess
import time
from pathlib import Path

TRACEFS = Path("/sys/kernel/tracing")
EVENTS = ("sched:sched_switch", "sched:sched_wakeup", "timer:hrtimer_start", "timer:hrtimer_expire_entry")


class Tracer:
    """Sets ftrace up for the events above and restores what it found."""

    def __init__(self, root: Path = TRACEFS, buffer_kb: int = 200_000):
        self.root, self.buffer_kb = root, buffer_kb
        self.saved: dict[str, str] = {}

    def _w(self, name: str, value: str) -> None:
        (self.root / name).write_text(value)

    def _append(self, name: str, value: str) -> None:
        # O_APPEND without the seek Python's "a" mode makes (tracefs refuses it).
        fd = os.open(self.root / name, os.O_WRONLY | os.O_APPEND)
        try:
            os.write(fd, value.encode() + b"\n")
        finally:
            os.close(fd)

    def start(self) -> None:
        if not (self.root / "trace").exists():
            subprocess.run(["mount", "-t", "tracefs", "nodev", str(self.root)], check=False,
                           capture_output=True)
        if not (self.root / "trace").exists():
            raise SystemExit(f"late_ticks: no tracefs at {self.root} (needs root and a kernel with ftrace)")
        if not os.access(self.root / "tracing_on", os.W_OK):
            raise SystemExit(f"late_ticks: {self.root} is not writable here (needs root)")
        for name in ("tracing_on", "trace_clock", "buffer_size_kb", "set_event"):
            self.saved[name] = (self.root / name).read_text()
        self._w("tracing_on", "0")
        self._w("trace", "")
        self._w("trace_clock", "mono")
        self._w("buffer_size_kb", str(self.buffer_kb))
        self._w("set_event", "")
        for ev in EVENTS:
            self._append("set_event", ev)
        self._w("tracing_on", "1")

    def stop(self, out: Path) -> None:
        self._w("tracing_on", "0")
        with open(self.root / "trace") as src, open(out, "w") as dst:
            for chunk in iter(lambda: src.read(1 << 20), ""):
                dst.write(chunk)
        self.restore()

    def restore(self) -> None:
        if not self.saved:
            return
        self._w("tracing_on", "0")
        self._w("set_event", "")
        for ev in self.saved["set_event"].split():
            self._append("set_event", ev)
        clock = re.search(r"\[(\w+)\]", self.saved["trace_clock"])
        if clock:
            self._w("trace_clock", clock[1])
        self._w("buffer_size_kb", self.saved["buffer_size_kb"].split()[0])
        self._w("trace", "")
        self._w("tracing_on", self.saved["tracing_on"].strip())
        self.saved = {}


def dualarm_children(parent: int) -> dict[str, int]:
    """``python -m dualarm_ros.<name>`` processes started by ``parent``: name -> pid."""
    found = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) != parent:
            continue
        for arg in cmd:
            if arg.startswith(b"dualarm_ros."):  # dualarm_ros.nodes.plant -> plant
                found[arg.decode().rsplit(".", 1)[-1]] = int(d.name)
    return found


def wait_for_plant(proc, timeout: float = 30.0) -> dict[str, int]:
    """run_all's children once the plant (or the composed graph) is among them."""
    end = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < end:
        kids = dualarm_children(proc.pid)
        if "plant" in kids or "compose" in kids:
            time.sleep(1.0)  # the others start alongside
            return dualarm_children(proc.pid)
        time.sleep(0.2)
    return {}


def threads_of(pid: int, name: str) -> dict[str, str]:
    """Thread id -> the name of the process ``pid`` it belongs to."""
    try:
        return {t: name for t in os.listdir(f"/proc/{pid}/task")}
    except OSError:
        return {}
