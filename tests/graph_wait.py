"""Waiting for the graph under test: until what a test needs is there, never for a fixed time.

On a loaded 2-core CI machine, start-up and DDS discovery take anything from one to tens
of seconds, so a fixed ``time.sleep`` before probing is either wasted time or a flaky
test. A test waits instead for the fact it needs (the plant stepping under commands, a
topic discovered, a launcher line printed, a file grown, a child started), with a
generous timeout, and a failure says what never became ready and what was seen.

- :func:`wait_until` polls any condition;
- :class:`Launched` is ``run_all`` (or any child) with its output read by a thread, so
  waiting on a line has a real timeout, and :meth:`Launched.wait_plant_time` waits for
  the progress line that reports a plant time; :meth:`Launched.interrupt` stops a run
  (given a long ``--duration``) once the test has seen what it needs, so a slow start-up
  never ends the run too early;
- :class:`Observer` is the graph seen from outside (``tests/graph_probe.py``, one JSON
  line per ``/diagnostics`` status), with :meth:`Observer.wait` on a status;
- :func:`child_pid` and :func:`wait_for_bytes` wait for a child process and a file.

A sleep that lets time pass on purpose (a stall that lasts 60 ms) is not a readiness wait
and stays a sleep.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
PY = sys.executable

#: How long a graph may take to become ready (s): start-up, discovery and the first
#: seconds of control on a loaded 2-core machine, with a wide margin.
READY_S = 120.0

#: A run's --duration (s) when the test stops it (:meth:`Launched.interrupt`) once it has
#: seen what it needs: longer than any start-up or restart, so none ends the run too early.
UNTIL_STOPPED_S = 300

PROGRESS = re.compile(r"^t = +([0-9.]+) s")


def wait_until(condition, what: str, timeout: float = READY_S, poll: float = 0.1, detail=None):
    """``condition()``'s first truthy value, polled every ``poll`` s.

    Raises AssertionError naming ``what`` (and ``detail()``, if given) after ``timeout`` s.
    """
    end = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() >= end:
            extra = detail() if detail is not None else ""
            raise AssertionError(f"{what}: not within {timeout:g} s" + (f"\n{extra}" if extra else ""))
        time.sleep(poll)


class Launched:
    """A child started with its stdout and stderr merged and read line by line by a thread."""

    def __init__(self, args: list[str], env: dict, **kw):
        self.proc = subprocess.Popen([PY, *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, **kw)
        self.pid = self.proc.pid
        self.lines: list[str] = []
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._lock:
                self.lines.append(line)

    def text(self) -> str:
        with self._lock:
            return "".join(self.lines)

    def _seen(self, start: int = 0) -> list[str]:
        with self._lock:
            return self.lines[start:]

    def line_count(self) -> int:
        """How many lines were read so far (a ``start`` for :meth:`wait_line`)."""
        with self._lock:
            return len(self.lines)

    def wait_line(self, pattern: str, what: str, timeout: float = READY_S, start: int = 0) -> str:
        """The first line matching ``pattern`` (a regex) from line ``start`` on, waiting for it."""
        rx = re.compile(pattern)

        def hit():
            for line in self._seen(start):
                if rx.search(line):
                    return line
            if self.proc.poll() is not None and not self._reader.is_alive():
                raise AssertionError(f"{what}: the process exited with code {self.proc.returncode} first:\n"
                                     + self.text()[-3000:])
            return None

        return wait_until(hit, what, timeout, detail=lambda: "output so far:\n" + self.text()[-3000:])

    def wait_progress(self, pred, what: str, timeout: float = READY_S, start: int = 0) -> tuple[float, str]:
        """The first progress line from line ``start`` on for which ``pred(plant_time, line)``
        holds, waiting for it: ``(plant time, line)``."""
        def hit():
            for line in self._seen(start):
                m = PROGRESS.match(line)
                if m is not None and pred(float(m.group(1)), line):
                    return float(m.group(1)), line
            if self.proc.poll() is not None and not self._reader.is_alive():
                raise AssertionError(f"{what}: the launcher exited with code {self.proc.returncode} first:\n"
                                     + self.text()[-3000:])
            return None

        return wait_until(hit, what, timeout, detail=lambda: "output so far:\n" + self.text()[-3000:])

    def wait_plant_time(self, seconds: float, timeout: float = READY_S) -> float:
        """Wait for run_all's progress line to report plant time >= ``seconds``; returns that time."""
        return self.wait_progress(lambda t, _line: t >= seconds, f"run_all reporting plant time >= {seconds:g} s",
                                  timeout)[0]

    def plant_time(self) -> float | None:
        """The plant time of run_all's newest progress line so far (s), None before the first."""
        for line in reversed(self._seen()):
            m = PROGRESS.match(line)
            if m is not None:
                return float(m.group(1))
        return None

    def finish(self, timeout: float) -> str:
        """Wait for the process to exit (killing it after ``timeout`` s); all its output."""
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            self._reader.join(10)
            raise AssertionError(f"still running after {timeout:g} s (killed):\n" + self.text()[-3000:]) from None
        self._reader.join(10)
        return self.text()

    def interrupt(self, timeout: float = 180.0) -> str:
        """Stop the process as Ctrl-C does (SIGINT: run_all stops every child cleanly and
        writes its summary), waiting for it; all its output."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        return self.finish(timeout)

    @property
    def returncode(self):
        return self.proc.returncode

    def kill(self) -> None:
        """Kill the process if it still runs (for ``finally``)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def plant_epoch(ra: Launched) -> int:
    """The wall-clock plant's epoch (ns), from its start-up line."""
    line = ra.wait_line(r"wall clock, epoch \d+", "the plant's start-up line")
    return int(re.search(r"epoch (\d+)", line).group(1))


def log_plant_time(line: str, epoch_ns: int) -> float:
    """The plant time (s) of a node's log line on the wall clock: its stamp (wall time, s)
    since the epoch."""
    stamp = re.search(r"\[(\d+)\.(\d+)\]", line)
    assert stamp, f"no log stamp in {line!r}"
    return (int(stamp.group(1)) * 1_000_000_000 + int(stamp.group(2).ljust(9, "0")[:9]) - epoch_ns) / 1e9


def run_all(args: list[str], env: dict, figures: bool = False, **kw) -> Launched:
    """``python -m dualarm_ros.run_all ARGS``, its output read as it comes; without the
    figures at the end (``--no-figures``: 2-3 s a run) unless ``figures``."""
    return Launched(["-m", "dualarm_ros.run_all", *args, *([] if figures else ["--no-figures"])], env, **kw)


def child_pid(parent: int, pattern: str, timeout: float = READY_S) -> int:
    """The PID of a child of ``parent`` whose command line matches ``pattern``, waiting for one."""
    def found():
        kids = subprocess.run(["pgrep", "-P", str(parent), "-f", pattern], capture_output=True,
                              text=True).stdout.split()
        return int(kids[0]) if kids else None

    return wait_until(found, f"a child of {parent} matching {pattern!r}", timeout, poll=0.2)


def children(parent: int) -> list[int]:
    """The PIDs of the children of ``parent`` now."""
    out = subprocess.run(["pgrep", "-P", str(parent)], capture_output=True, text=True).stdout.split()
    return [int(p) for p in out]


def wait_for_bytes(path: Path, n: int, timeout: float = READY_S) -> None:
    """Wait until the file at ``path`` is larger than ``n`` bytes."""
    def size():
        return path.stat().st_size if path.exists() else -1

    wait_until(lambda: size() > n, f"{path} growing past {n} bytes", timeout, poll=0.2,
               detail=lambda: f"size now {size()} bytes")


class Observer:
    """The graph seen from outside: ``tests/graph_probe.py`` in a child, its JSON lines kept.

    Each line is a ``/diagnostics`` status ``{"t", "name", "level", "message", "values"}``
    (``t`` is ``time.monotonic()``, the same clock as this process's), or, with
    ``--rates`` or ``--publish-bad``, a ``"_graph"`` record every 0.5 s with the topic
    types, message counts and bad messages sent so far.
    """

    def __init__(self, env: dict, *flags: str, command_prefix: tuple = (), cwd=None, log=None):
        from dualarm_ros.runtime.process import die_with_parent

        cmd = [*command_prefix, PY, str(HERE / "graph_probe.py"), *flags]
        self.proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, cwd=cwd, preexec_fn=die_with_parent,
                                     stderr=log if log is not None else subprocess.PIPE, text=True)
        self.records: list[dict] = []
        self._lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True).start()
        if log is None:
            self._err: list[str] = []
            threading.Thread(target=lambda: self._err.extend(self.proc.stderr), daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            try:
                item = json.loads(line)
            except ValueError:
                continue
            with self._lock:
                self.records.append(item)

    def since(self, name: str, t: float = 0.0) -> list[dict]:
        with self._lock:
            return [r for r in self.records if r["name"] == name and r["t"] >= t]

    def latest(self, name: str) -> dict | None:
        seen = self.since(name)
        return seen[-1] if seen else None

    def wait(self, name: str, pred, what: str, timeout: float = READY_S, since: float = 0.0) -> dict:
        """The first record named ``name`` (since monotonic time ``since``) for which ``pred`` holds."""
        def hit():
            for r in self.since(name, since):
                if pred(r):
                    return r
            if self.proc.poll() is not None:
                raise AssertionError(f"{what}: the observer exited with code {self.proc.returncode}"
                                     f"\n{''.join(getattr(self, '_err', []))[-2000:]}")
            return None

        return wait_until(hit, what, timeout, detail=lambda: self.describe(since))

    def describe(self, since: float = 0.0) -> str:
        """What was seen: the last two statuses of each node and the last graph record, the
        plant's last (what a wall-clock failure turns on: its mode, time and counts)."""
        parts = []
        for name in ("_graph", "dualarm/reference", "dualarm/controller", "dualarm/plant"):
            seen = self.since(name, since)
            parts.append(f"{len(seen)} {name} records since then, the last: {json.dumps(seen[-2:])[-1500:]}")
        return "\n".join(parts)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def steps(status: dict) -> int:
    """The plant's step count in a ``dualarm/plant`` status."""
    return int(status["values"].get("steps", -1))
