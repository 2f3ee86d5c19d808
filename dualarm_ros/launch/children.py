"""The launcher's children: their commands, environment and parameters, and stopping them.

Each node runs as a child process of ``sys.executable`` (the venv's Python, so the ROS
wheels' environment carries over) and holds the read end of the launcher's lifeline
(:mod:`dualarm_ros.runtime.lifeline`), so a launcher that dies takes its children with it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from ..runtime.process import cpu_ticks
from ..runtime.topics import RECORDER_NODE
from ..runtime.transport import discovery_profile

#: The graph's nodes, in start order.
NODES = ("plant", "controller", "reference")
#: Every node run_all starts (the fully qualified names): the Foxglove bridge reads the
#: parameters of these and of no other node, and writes only those of the schema.
GRAPH_NODES = tuple(f"/{n}" for n in NODES) + ("/viz", "/recorder", "/run_all_monitor")

#: --rt: the 1 kHz processes get this SCHED_FIFO priority (the rest stay SCHED_OTHER).
RT_PRIORITY = 40


RT_CHILDREN = ("plant", "controller", "graph")


#: The observers: on the wall clock they read the loop and run below it (nice
#: :data:`OBSERVER_NICE`), so a busy, stopped or flooded observer takes CPU from the loop's
#: processes only when these leave it idle. Not on the sim clock, where the lockstep waits
#: for its keep-all readers: there a starved recorder would slow the whole graph. Any user
#: may raise a process's nice value; only root lowers it again.
OBSERVERS = ("viz", "record", "foxglove")
OBSERVER_NICE = 10


def lower_priority(pid: int, threads: bool = False) -> None:
    """Raise the nice value of process ``pid`` by :data:`OBSERVER_NICE` (its threads start at
    the new value), or with ``threads`` of each of its threads but the main one (run_all's
    own monitor and DDS threads: the main thread spawns children, which inherit its value).
    Silently nothing where not permitted."""
    from pathlib import Path

    tids = [pid] if not threads else [int(t.name) for t in Path(f"/proc/{pid}/task").iterdir()
                                      if t.name.isdigit() and int(t.name) != pid]
    for tid in tids:
        try:
            os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + OBSERVER_NICE))
        except OSError:
            pass


def child_env(name: str, args, env: dict) -> dict:
    """The child's environment with the optional levers, which the child applies itself
    (``dualarm_ros.runtime.levers``, ``dualarm_ros.runtime.process.apply_levers``): ``--rt`` SCHED_FIFO for the 1 kHz
    processes on the wall clock; ``--affinity`` the 1 kHz processes on the last CPU and
    everything else on the others."""
    env = dict(env)
    if args.clock == "sim":
        # The lockstep waits for its slowest path anyway, and a recording must be complete:
        # shared memory does not drop a message a busy observer has not read yet; UDP on a
        # loaded machine did (/clock, kept 1 deep). The wall clock takes UDP, so no observer
        # can hold the loop back (runtime/transport.py).
        env.setdefault("DUALARM_TRANSPORT", "middleware")
    if name == "graph" and args.clock == "wall":
        # The composed loop hands its streams over by call; what goes out is only the
        # observers' copies, so a Fast DDS thread sends them, not the loop's thread. Measured
        # per thread over 6 s of the default graph with the recorder, two pairs: the process
        # 52.8-60.2 % of a core (loop thread 32-38 %) against 70.5-76.0 % (55-61 %)
        # synchronous, where Fast DDS's event thread alone took 13-14 % (docs/performance.md).
        env.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "ASYNCHRONOUS")
    if getattr(args, "rt", False) and name in RT_CHILDREN and args.clock == "wall":
        env["DUALARM_RT"] = str(RT_PRIORITY)
    if getattr(args, "affinity", False):
        cpus = sorted(os.sched_getaffinity(0))
        if len(cpus) > 1:
            mine = cpus[-1:] if name in RT_CHILDREN else cpus[:-1]
            env["DUALARM_CPUS"] = ",".join(str(c) for c in mine)
    return env


def build_env(args) -> dict:
    env = dict(os.environ)
    # Longer initial discovery announcements for every child and the monitor (the loop's
    # processes on the wall clock replace it with their own profile, which has them too).
    env.update(discovery_profile(env))
    if args.discovery == "localhost":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    else:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    if args.domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(args.domain_id)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def node_params(name: str, args, epoch_ns: int) -> dict:
    """The parameters run_all gives node ``name`` (besides the user's --set and params file)."""
    params = {"scenario": args.scenario, "sim.duration": float(args.duration)}
    if name == "viz":  # an observer: it draws the states' stamps, on either clock
        return dict(params, use_sim_time=True) if args.clock == "sim" else params
    # Each node follows the sources run_all launched (runtime/sources.py), by node name.
    params.update({"plant": {"follow.controller": "/controller"},
                   "controller": {"follow.plant": "/plant", "follow.reference": "/reference"}}.get(name, {}))
    if args.clock == "sim":
        # The plant is the clock source; the others follow /clock.
        params["lockstep"] = True
        if name in ("plant", "controller"):
            params["observers"] = 1 + (1 if args.record else 0)
            if args.record:
                params["recorder"] = RECORDER_NODE
        if name != "plant":
            params["use_sim_time"] = True
    else:
        params["epoch_ns"] = int(epoch_ns)
        if getattr(args, "compose", False) and name in NODES:
            # The composed loop's own CPU: compiled kernels (a --set of the user's still wins).
            params["graph.compiled_kernels"] = True
    # The plant's timing file always (run_all's verdict reads its whole-run counts), the
    # controller's with --timing.
    timing = getattr(args, "timing", None) or (getattr(args, "counts_dir", None) if name == "plant" else None)
    if timing and name in ("plant", "controller"):
        params["timing_file"] = str(Path(timing).resolve() / f"{name}.npz")
    return params


def _ros_value(v) -> str:
    return ("true" if v else "false") if isinstance(v, bool) else str(v)


def user_args(args) -> list[str]:
    """--set items and the params file, then the log level: the same for every node."""
    out = []
    for item in args.set or []:
        out += ["-p", item.replace("=", ":=", 1) if ":=" not in item else item]
    if args.params_file:
        out += ["--params-file", str(args.params_file)]
    if not args.verbose:
        out += ["--log-level", "warn"]
    return out


def node_command(name: str, args, epoch_ns: int) -> list[str]:
    cmd = [sys.executable, "-m", f"dualarm_ros.nodes.{name}", "--ros-args"]
    for key, value in node_params(name, args, epoch_ns).items():
        cmd += ["-p", f"{key}:={_ros_value(value)}"]
    return cmd + user_args(args)


def collected_path(workdir: Path) -> Path:
    """Where the composed graph writes the states it collected for run_all."""
    return workdir / "collected.npz"


def compose_command(args, epoch_ns: int, workdir: Path) -> list[str]:
    """One process for the three nodes; node-specific parameters go in a params file. It also
    collects the states run_all summarises (:func:`collected_path`). On the wall clock the
    nodes hand their streams over by call (``--intra``, :mod:`dualarm_ros.runtime.intra`) and
    the viz node is a process of its own (an observer, at a lower priority); on the sim clock
    viz is a node of this process."""
    import yaml

    wall = args.clock == "wall"
    nodes = list(NODES) + (["viz"] if getattr(args, "viz", False) and not wall else [])
    sections = {name: {"ros__parameters": node_params(name, args, epoch_ns)} for name in nodes}
    path = workdir / "compose_params.yaml"
    path.write_text(yaml.safe_dump(sections, sort_keys=False))
    extra = ["--collect", str(collected_path(workdir))] + (["--intra"] if wall else [])
    return ([sys.executable, "-m", "dualarm_ros.nodes.compose", "--nodes", ",".join(nodes)] + extra
            + ["--ros-args", "--params-file", str(path)] + user_args(args))


#: How many of a child's last stderr lines a failure report quotes.
STDERR_TAIL_LINES = 5


def spawn(cmd: list[str], env: dict, pass_fds=()) -> subprocess.Popen:
    """Start a child whose stderr is the user's (inherited: it reaches the user live and
    survives the launcher), and whose fatal and configuration lines are also written to a
    file of its own (``runtime.process.say``), so that a child that dies can be reported
    with its reason (:func:`death_report`)."""
    import tempfile

    from ..runtime.process import ERROR_FILE_ENV

    fd, path = tempfile.mkstemp(prefix="dualarm-child-", suffix=".err")
    os.close(fd)
    p = subprocess.Popen(cmd, env=dict(env, **{ERROR_FILE_ENV: path}), pass_fds=pass_fds)
    p.error_file = path
    return p


def _last_words(p) -> list[str]:
    path = getattr(p, "error_file", None)
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            return [line.rstrip() for line in f if line.strip()][-STDERR_TAIL_LINES:]
    except (OSError, TypeError):
        return []


def finish_tees(children, timeout: float = 2.0) -> None:
    """Remove the stopped children's error files (their contents were reported)."""
    for p in children:
        path = getattr(p, "error_file", None)
        if path:
            try:
                os.unlink(path)
            except OSError:
                pass


def death_report(name: str, p: subprocess.Popen, when: str = "") -> str:
    """Why child ``name`` stopped (``when``: e.g. " during start-up"): its exit code (or
    signal) and the last lines it reported (``runtime.process.say``)."""
    rc = p.returncode
    how = f"exited with code {rc}"
    if rc is not None and rc < 0:
        try:
            how = f"was killed by {signal.Signals(-rc).name}"
        except ValueError:
            pass
    tail = _last_words(p)
    return f"child '{name}' {how}{when}" + (f"; it said: {' | '.join(tail)}" if tail else "")


def cpu_percent(children: dict, cpu0: dict) -> dict:
    """CPU share of each child since it started, in percent of one core."""
    now = time.monotonic()
    hz = os.sysconf("SC_CLK_TCK")
    out = {}
    for name, p in children.items():
        elapsed = now - cpu0.get(f"_wall:{name}", cpu0.get("_wall", now))
        a, b = cpu0.get(name), cpu_ticks(p.pid)
        if a is not None and b is not None and elapsed > 0:
            out[name] = round(100.0 * (b - a) / hz / elapsed, 1)
    return out


def stop_children(children: dict, timeout: float = 5.0) -> list[str]:
    """SIGINT every child, wait, then SIGTERM and SIGKILL the stubborn ones.

    A child still running ``timeout`` s after SIGINT is asked for its threads' stacks
    first (SIGUSR1, :func:`dualarm_ros.runtime.process.dump_stacks_on_sigusr1`; they go to its
    stderr), so the report says where it was stuck. Returns the names of the children
    that had to be killed.
    """
    for p in children.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    killed = []
    for sig in (signal.SIGTERM, signal.SIGKILL):
        deadline = time.monotonic() + timeout
        for p in children.values():
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        alive = {n: p for n, p in children.items() if p.poll() is None}
        if not alive:
            return killed
        for name, p in alive.items():
            if sig == signal.SIGTERM:
                print(f"run_all: child '{name}' (pid {p.pid}) did not stop within {timeout:g} s of SIGINT; "
                      "its threads' stacks follow; sending SIGTERM", file=sys.stderr, flush=True)
                p.send_signal(signal.SIGUSR1)
            else:
                print(f"run_all: child '{name}' (pid {p.pid}) did not stop on SIGTERM either; sending SIGKILL",
                      file=sys.stderr, flush=True)
                killed.append(name)
        if sig == signal.SIGTERM:
            time.sleep(0.5)  # the stacks are written before SIGTERM can end the process
        for p in alive.values():
            p.send_signal(sig)
    for p in children.values():
        p.wait()
    return killed


def teardown_verdict(returncodes: dict, killed: list) -> tuple[int, list[str]]:
    """Exit code and messages for a run that completed, from how its children ended.

    A child that exited with an error fails the run (1). One that hung while shutting
    down after a complete run, and had to be killed (``stop_children``), does not: its
    results are in, and the middleware's teardown is what hung (seen in rclpy's
    ``destroy_node``). It is reported as a warning, with its stacks printed above.
    """
    code, lines = 0, []
    for name, rc in returncodes.items():
        if rc in (0, None, -signal.SIGINT, -signal.SIGTERM):
            continue
        if name in killed or rc == -signal.SIGALRM:
            # SIGALRM: its own grace timer ended it (runtime/lifeline.py) after it hung in the
            # teardown, as a SIGKILL from here would have.
            lines.append(f"run_all: WARNING: child '{name}' hung while shutting down (its stacks are above) and "
                         "was killed; the run had completed, so its results stand")
        else:
            lines.append(f"run_all: child '{name}' exited with code {rc}")
            code = 1
    return code, lines



def recover_bag(bag) -> str:
    """What to say after the recorder had to be killed: its bag repaired, complete records kept.

    A recorder that does not close its bag within its grace (a loaded machine, a teardown
    that hung) is SIGKILLed, which leaves the MCAP without its summary; run_all repairs it
    (``record --repair``) so that the bag it names opens.
    """
    from ..bag import BagError, repair

    try:
        report = repair(bag)
    except BagError as err:
        return f"run_all: the recorder was killed before it closed its bag, and repairing it failed: {err}"
    if not report["rewritten"]:
        return f"run_all: the recorder was killed after it closed its bag; {bag} is complete"
    return (f"run_all: the recorder was killed before it closed its bag; repaired {bag}: "
            f"{report['message_count']} messages kept (any it had not yet written are lost)")
