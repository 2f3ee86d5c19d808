"""The whole suite, as ``make test`` runs it: ``python tests/suite.py``.

Three parts, all always run, and the suite passes when all do:

- the tests marked ``wall`` (judged on a wall-clock graph keeping real time: holds, late
  ticks, tracking), one at a time, in the foreground, where their output comes as it goes;
- the other tests that start ROS nodes (marked ``ros``: sim-clock graphs, and wall-clock
  ones judged on what they do, not on their timing), on every core (pytest-xdist, each
  test on its own ROS domain), after the wall part;
- the offline tests (no ROS node: the library, the commands without a graph, doctests).

Where this process may make a cgroup of the v1 ``cpu`` controller (root), the offline part
runs *beside* the other two, in a group of its own with ``cpu.idle`` set and no real-time
budget: its processes run only on CPU time nothing else wants (a waking process of the
other parts preempts them at once, as it would a ``SCHED_IDLE`` task). The graphs of the
other two parts then have the CPU they need, and the machine is busy in the background, as
a user's is. The offline part's output is kept in a file and printed at the end. The
graphs' tests do not run in that group: a wall-clock graph given only the CPU left over
fell behind the wall clock and never reached 1 s of plant time, and a sim-clock graph whose
recorder was killed stepped on its own under the watchdog for longer than it does on a
loaded machine. Where no such group can be made, the parts run one after the other, as
these commands by hand do:

    python -m pytest -m "not wall" -n auto --dist worksteal
    python -m pytest -m wall

Before the offline part, numba's kernels are compiled into the checkout's cache once
(:func:`warm`), so the test processes load them instead of compiling them side by side.
``--sequential`` runs the parts one after the other anyway.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CGROUP_CPU = Path("/sys/fs/cgroup/cpu")
EVERYTHING_BUT_WALL = ["-m", "not wall", "--dist", "worksteal"]
OFFLINE = ["-m", "not wall and not ros", "--dist", "worksteal"]
GRAPHS = ["-m", "ros and not wall", "--dist", "worksteal"]
WALL = ["-m", "wall"]


def idle_group(root: Path = CGROUP_CPU) -> Path | None:
    """A new cgroup under ``root`` with ``cpu.idle`` = 1 and (as every new v1 group) a
    real-time budget of 0, or None where it cannot be made (not root, no cgroup v1 cpu
    controller, a kernel without ``cpu.idle``)."""
    path = root / f"dualarm-suite-{os.getpid()}"
    try:
        path.mkdir()
    except OSError:
        return None
    try:
        (path / "cpu.idle").write_text("1")
        if (path / "cpu.rt_runtime_us").read_text().strip() != "0":
            raise OSError("the group has a real-time budget")
    except OSError:
        remove_group(path)
        return None
    return path


def remove_group(path: Path) -> None:
    """Remove the group (once empty); a process still in it moves to the root group first."""
    try:
        for pid in (path / "cgroup.procs").read_text().split():
            try:
                (path.parent / "cgroup.procs").write_text(pid)
            except OSError:
                pass
        path.rmdir()
    except OSError:
        pass


def warm() -> None:
    """Compile numba's kernels into the checkout's disk cache (:mod:`dualarm_sim.jit`) once,
    before the tests: in a fresh clone every test process that ran a kernel before the
    cache was written compiled it itself, several at a time (the closed loop alone takes
    about 11 s of CPU; a checkout's offline part took 545 s, a fresh clone's 650-660 s)."""
    from dualarm_sim import jit

    if not jit.ENABLED:
        return
    from dualarm_ros.run_all import warm_kernels
    from dualarm_sim.params.scenario import load_scenario
    from dualarm_sim.simulation.simulator import simulate

    sc = load_scenario("paper")
    simulate(sc)      # the closed loop
    warm_kernels(sc)  # the plant's and the reference's, as run_all does before its nodes start


def offline(workers: str) -> None:
    """The offline part in this process: :func:`warm`, then pytest in its place."""
    warm()
    argv = [sys.executable, "-m", "pytest", *OFFLINE, "-n", workers, "-p", "no:cacheprovider"]
    os.execv(sys.executable, argv)


def pytest(args: list[str], **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "pytest", *args], cwd=ROOT, **kw)


def wait(proc: subprocess.Popen) -> int:
    try:
        return proc.wait()
    except KeyboardInterrupt:
        stop(proc)
        raise


def stop(proc: subprocess.Popen) -> None:
    """SIGINT to the part's whole process group, then SIGKILL if it lingers."""
    for sig, grace in ((signal.SIGINT, 30), (signal.SIGKILL, 10)):
        try:
            os.killpg(proc.pid, sig)
            proc.wait(grace)
            return
        except (ProcessLookupError, subprocess.TimeoutExpired):
            continue


def verdict(name: str, code: int, seconds: float) -> str:
    return f"{name} {'passed' if code == 0 else f'FAILED (exit {code})'} after {seconds:.0f} s"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sequential", action="store_true", help="run the parts one after the other")
    ap.add_argument("--offline", metavar="WORKERS", help=argparse.SUPPRESS)  # the background part itself
    ap.add_argument("--log", type=Path, default=ROOT / "out" / "test" / "offline.txt",
                    help="where the offline part's output is kept while the others run")
    args = ap.parse_args(argv)
    if args.offline:
        offline(args.offline)
    t0 = time.monotonic()
    group = None if args.sequential else idle_group()
    if group is None:
        print("suite: the tests but the wall ones, then the wall ones (no idle cgroup here, or --sequential)",
              flush=True)
        warm()
        rest = wait(pytest(EVERYTHING_BUT_WALL + ["-n", "auto"], start_new_session=True))
        t_rest = time.monotonic() - t0
        wall = wait(pytest(WALL, start_new_session=True))
        t_wall = time.monotonic() - t0 - t_rest
        lines = [verdict("everything but the wall part", rest, t_rest), verdict("wall part", wall, t_wall)]
        codes = [rest, wall]
    else:
        args.log.parent.mkdir(parents=True, exist_ok=True)
        print(f"suite: the wall part, then the other graph tests; the offline part beside them in the idle "
              f"cgroup {group} (no real-time budget), its output in {args.log}, printed at the end", flush=True)
        procs = str(group / "cgroup.procs")

        def into_group():
            with open(procs, "w") as f:
                f.write(str(os.getpid()))

        with open(args.log, "w") as log:
            # One worker more than the cores: a worker that waits leaves its core to the
            # others. The cache plugin of one part only: two sessions would write the same files.
            workers = str((os.cpu_count() or 1) + 1)
            background = subprocess.Popen([sys.executable, __file__, "--offline", workers], cwd=ROOT, stdout=log,
                                          stderr=subprocess.STDOUT, start_new_session=True, preexec_fn=into_group)
            try:
                wall = wait(pytest(WALL, start_new_session=True))
                t_wall = time.monotonic() - t0
                graphs = wait(pytest(GRAPHS + ["-n", "auto", "-p", "no:cacheprovider"], start_new_session=True))
                t_graphs = time.monotonic() - t0 - t_wall
                rest = wait(background)
                t_rest = time.monotonic() - t0
            finally:
                if background.poll() is None:
                    stop(background)
                remove_group(group)
        print(f"\nsuite: the offline part's output ({args.log}):", flush=True)
        sys.stdout.write(args.log.read_text())
        lines = [verdict("wall part", wall, t_wall), verdict("other graph tests", graphs, t_graphs),
                 verdict("offline part (beside them)", rest, t_rest)]
        codes = [wall, graphs, rest]
    print(f"suite: {'; '.join(lines)}; {time.monotonic() - t0:.0f} s in all", flush=True)
    return 0 if not any(codes) else 1


if __name__ == "__main__":
    sys.exit(main())
