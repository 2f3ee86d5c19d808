"""Start the whole graph as processes: ``python -m dualarm_ros.run_all [options]``.

Starts ``plant``, ``controller`` and ``reference`` (and, with ``--record DIR``, the
recorder) as child processes of ``sys.executable``, prints a progress line about once a
second (plant time, tracking error, internal-force error, controller rate), and at the
end a summary with the same metrics as ``dualarm_sim`` (``dualarm_sim.metrics``).

- ``--clock wall`` (default): real time. All nodes share one epoch (plant time 0 on the
  wall clock), chosen a moment after start-up.
- ``--clock sim``: lockstep. The plant publishes ``/clock``, every node runs with
  ``use_sim_time``, and the plant advances one period per command: deterministic, and as
  fast as the CPU allows.

On the wall clock, the 1 kHz processes run SCHED_FIFO (``--rt``, default on) and, with
``--idle-poll``, run_all holds the kernel's PM QoS request that keeps idle CPUs polling
(:mod:`dualarm_ros.pm_qos`), each where the OS allows it and silently not otherwise.

DDS discovery stays on loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) unless
``--discovery subnet`` is given. Ctrl-C or SIGTERM stops every child cleanly. A child that
dies makes the launcher stop the others and exit non-zero, naming the child and its exit
code. ``--output DIR`` writes ``summary.json`` and the collected arrays (``run.npz``).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from dualarm_sim.metrics import summarize
from dualarm_sim.params import load_scenario

from .pm_qos import hold_idle_poll, release

NODES = ("plant", "controller", "reference")
EXIT_INTERRUPTED = 130


try:  # loaded here, in the parent: a child must not dlopen between fork and exec
    _LIBC = ctypes.CDLL("libc.so.6", use_errno=True)
except OSError:
    _LIBC = None


def _pdeathsig():
    """Children die with the launcher even if it is SIGKILLed (Linux prctl)."""
    if _LIBC is not None:
        _LIBC.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


#: --rt: the 1 kHz processes get this SCHED_FIFO priority (the rest stay SCHED_OTHER).
RT_PRIORITY = 40
RT_CHILDREN = ("plant", "controller", "graph")


def child_env(name: str, args, env: dict) -> dict:
    """The child's environment with the optional levers, which the child applies itself
    (``dualarm_ros.common.apply_levers_from_env``): ``--rt`` SCHED_FIFO for the 1 kHz
    processes on the wall clock; ``--affinity`` the 1 kHz processes on the last CPU and
    everything else on the others."""
    env = dict(env)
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
    if args.clock == "sim":
        # The plant is the clock source; the others follow /clock.
        params["lockstep"] = True
        if name in ("plant", "controller"):
            params["observers"] = 1 + (1 if args.record else 0)
        if name != "plant":
            params["use_sim_time"] = True
    else:
        params["epoch_ns"] = int(epoch_ns)
    if getattr(args, "timing", None) and name in ("plant", "controller"):
        params["timing_file"] = str(Path(args.timing).resolve() / f"{name}.npz")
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
    cmd = [sys.executable, "-m", f"dualarm_ros.{name}", "--ros-args"]
    for key, value in node_params(name, args, epoch_ns).items():
        cmd += ["-p", f"{key}:={_ros_value(value)}"]
    return cmd + user_args(args)


def compose_command(args, epoch_ns: int, workdir: Path) -> list[str]:
    """One process for the three nodes; node-specific parameters go in a params file."""
    import yaml

    sections = {name: {"ros__parameters": node_params(name, args, epoch_ns)} for name in NODES}
    path = workdir / "compose_params.yaml"
    path.write_text(yaml.safe_dump(sections, sort_keys=False))
    return [sys.executable, "-m", "dualarm_ros.compose", "--ros-args", "--params-file", str(path)] + user_args(args)


class Monitor:
    """A node in the launcher: collects what the graph publishes, for progress and summary.

    Subscriptions are raw (serialized bytes) so the launcher keeps up with 1 kHz in
    lockstep; messages are decoded once, at the end.
    """

    def __init__(self, k: int, lockstep: bool):
        import rclpy
        from rclpy.node import Node

        from rclpy.qos import QoSProfile

        from .common import QOS_STREAM
        from .record import DEPTH

        # A reader queue as deep as the recorder's (1 s of a 1 kHz stream): the equivalence
        # check needs every state, and this process competes for the CPU with the graph. With
        # QOS_STREAM's 300, a loaded CI run once missed 91 of 10,000 object states.
        qos = QoSProfile(history=QOS_STREAM.history, depth=DEPTH, reliability=QOS_STREAM.reliability,
                         durability=QOS_STREAM.durability)
        self.rclpy = rclpy
        self.node = Node("run_all_monitor")
        if lockstep:
            from rclpy.parameter import Parameter
            self.node.set_parameters([Parameter("use_sim_time", value=True)])
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState

        # /controller/state holds everything the summary needs (e, e_FI, the commands); the
        # object state is collected on the sim clock only, for the equivalence check. Fewer
        # 1 kHz subscriptions leave the CPU to the graph.
        self.raw = {"object": [], "state": []}
        self.types = {"object": Odometry, "state": JointState}
        if lockstep:
            self.node.create_subscription(Odometry, "object/state", self.raw["object"].append, qos,
                                          raw=True)
        self.node.create_subscription(JointState, "controller/state", self.raw["state"].append, qos, raw=True)
        self.diag = {}
        self.node.create_subscription(DiagnosticArray, "diagnostics", self.on_diag, 10)
        # The nodes' lean loop in a thread: rclpy's executor alone costs ~200 µs per message
        # and, with the graph competing for the CPU, lost part of a 1 kHz stream.
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        import threading

        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        from .common import spin_with_deadlines

        try:
            spin_with_deadlines(self.rclpy, self.executor, [self.node], keep_going=lambda: self.running,
                                shutdown=False)
        except Exception:
            if self.running and self.rclpy.ok():  # not a shutdown while spinning: say what broke
                import traceback

                traceback.print_exc()

    def close(self) -> None:
        """Stop the executor thread before anything is destroyed (else rcl aborts at exit)."""
        self.running = False
        self.thread.join()
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()

    def on_diag(self, msg) -> None:
        for st in msg.status:
            self.diag[st.name] = (st.level, st.message, {kv.key: kv.value for kv in st.values})

    def spin_for(self, seconds: float) -> None:
        time.sleep(seconds)

    def latest(self, key):
        from rclpy.serialization import deserialize_message

        if not self.raw[key]:
            return None
        return deserialize_message(self.raw[key][-1], self.types[key])

    def decode(self, key) -> list:
        from rclpy.serialization import deserialize_message

        t = self.types[key]
        return [deserialize_message(b, t) for b in self.raw[key]]


def _t(stamp, epoch_ns) -> float:
    return (stamp.sec * 1_000_000_000 + stamp.nanosec - epoch_ns) / 1e9


def collect(mon: Monitor, epoch_ns: int, dt: float, k: int) -> dict:
    """Arrays aligned on plant ticks, as dualarm_sim.simulate lays them out."""
    obj = mon.decode("object")
    st = mon.decode("state")
    tick = lambda s: int(round(_t(s, epoch_ns) / dt))  # noqa: E731
    x = {tick(m.header.stamp): (m.pose.pose.position.x, m.pose.pose.position.y) for m in obj}
    e, e_FI, tau = {}, {}, {}
    for m in st:
        kk = tick(m.header.stamp)
        e[kk] = (m.position[0], m.position[1])
        e_FI[kk - 1] = tuple(m.position[10:10 + 2 * k])  # measured sample of tick kk - 1
        tau[kk] = tuple(m.position[10 + 2 * k:10 + 4 * k])  # commanded for [t, t + dt)
    ticks = sorted(set(e) & set(e_FI) & set(tau))
    return {"t": np.array([kk * dt for kk in ticks]),
            "e": np.array([e[kk] for kk in ticks]), "e_FI": np.array([e_FI[kk] for kk in ticks]),
            "tau": np.array([tau[kk] for kk in ticks]).reshape(len(ticks), k, 2),
            "x_all_ticks": np.array(sorted(x)), "x_all": np.array([x[kk] for kk in sorted(x)])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dualarm_ros.run_all", description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=30.0, help="plant time to run (s, default 30)")
    ap.add_argument("--clock", choices=("wall", "sim"), default="wall")
    ap.add_argument("--scenario", default="paper", help="scenario name or YAML path (default paper)")
    ap.add_argument("--params-file", type=Path, help="ROS 2 params file passed to every node")
    ap.add_argument("--set", action="append", metavar="NAME=VALUE",
                    help="override a parameter on every node, e.g. controller.K_I=0.5 (repeatable)")
    ap.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID for the graph (default: inherited)")
    ap.add_argument("--discovery", choices=("localhost", "subnet"), default="localhost",
                    help="DDS discovery range (default localhost; subnet for multi-host use)")
    ap.add_argument("--record", type=Path, metavar="DIR", help="record the run to a rosbag2 MCAP bag in DIR")
    ap.add_argument("--output", type=Path, metavar="DIR", help="write summary.json and run.npz here")
    ap.add_argument("--startup", type=float, default=4.0, help="wall seconds allowed for start-up (wall clock)")
    ap.add_argument("--verbose", action="store_true", help="children log at info level")
    ap.add_argument("--timing", type=Path, metavar="DIR",
                    help="plant and controller write their per-tick timing of the whole run to DIR/<node>.npz "
                         "(what dualarm_ros.bench reads)")
    ap.add_argument("--restart", action="append", choices=("controller", "reference"), default=[],
                    metavar="NODE", help="restart this child when it dies (controller or reference; repeatable) "
                                         "instead of stopping the graph")
    ap.add_argument("--rt", action=argparse.BooleanOptionalAction, default=True,
                    help="wall clock: run plant and controller with SCHED_FIFO priority where the OS allows it, "
                         "silently not otherwise (default on; --no-rt turns it off)")
    ap.add_argument("--idle-poll", action="store_true",
                    help="wall clock: for the run, ask the kernel to keep idle CPUs polling instead of sleeping "
                         "(PM QoS, /dev/cpu_dma_latency = 0 us, as cyclictest does), so a loop's timer wake-up "
                         "does not wait for a CPU to leave an idle state. Released when run_all exits; silently "
                         "not where not permitted. Off by default: on this project's test VM it helped a lone "
                         "loop but made the graph's late ticks worse (README: 'Where the plant's late ticks "
                         "come from')")
    ap.add_argument("--affinity", action="store_true",
                    help="pin plant and controller to the last CPU and the other children to the rest "
                         "(silently not where impossible)")
    ap.add_argument("--compose", action="store_true",
                    help="run plant, controller and reference as nodes of one process on one thread "
                         "(like a component container); the graph seen from outside is the same")
    args = ap.parse_args(argv)

    if args.record:
        import importlib.util

        if importlib.util.find_spec("dualarm_ros.record") is None:
            print("run_all: --record needs the recorder (dualarm_ros.record), which is not part of this "
                  "version yet", file=sys.stderr)
            return 2
    if args.timing:
        args.timing.mkdir(parents=True, exist_ok=True)
    sc = load_scenario(args.scenario)
    env = build_env(args)
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID") if k in env})
    epoch_ns = 0 if args.clock == "sim" else time.time_ns() + int(args.startup * 1e9)
    # Held by this process until it exits (the children's loops benefit; nothing persists).
    idle_poll = hold_idle_poll() if args.clock == "wall" and args.idle_poll else None
    children: dict[str, subprocess.Popen] = {}
    stop = {"signal": None}

    def on_signal(signum, _frame):
        stop["signal"] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    import rclpy

    rclpy.init(args=["--ros-args", "--log-level", "warn"], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    mon = Monitor(sc.k, args.clock == "sim")
    names = ["graph"] if args.compose else list(NODES)
    if args.record:
        names.append("record")
    wall0 = time.monotonic()
    failed = None
    workdir = Path(tempfile.mkdtemp(prefix="dualarm_run_all_"))
    cpu0 = {}  # CPU ticks per child once the loop runs (start-up excluded)
    commands: dict[str, list[str]] = {}
    events: list[dict] = []  # children that died and what run_all did about it
    dead: dict[str, subprocess.Popen] = {}
    try:
        for name in names:
            if name == "graph":
                cmd = compose_command(args, epoch_ns, workdir)
            else:
                cmd = node_command(name, args, epoch_ns)
            if name == "record":
                # arms: the recorder subscribes to every /arm<i>/wrench before the plant starts
                cmd = [sys.executable, "-m", "dualarm_ros.record", str(args.record), "--ros-args",
                       "-p", f"arms:={sc.k}"] + (["-p", "use_sim_time:=true"] if args.clock == "sim" else []) + \
                      ([] if args.verbose else ["--log-level", "warn"])
            commands[name] = cmd
            children[name] = subprocess.Popen(cmd, env=child_env(name, args, env), preexec_fn=_pdeathsig)
        dt = sc.sim.dt
        last_print = time.monotonic()
        print(f"run_all: {', '.join(names)} on ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')}, "
              f"discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}, clock {args.clock}, "
              f"{args.duration:g} s{', idle CPUs polling (PM QoS)' if idle_poll is not None else ''}", flush=True)
        t_plant = 0.0
        last_progress = time.monotonic() + args.startup + 30.0  # start-up and discovery first
        while stop["signal"] is None:
            mon.spin_for(0.1)
            for name, p in list(children.items()):
                if p.poll() is None:
                    continue
                ev = {"child": name, "exit_code": p.returncode, "died_at_s": t_plant}
                events.append(ev)
                if name in args.restart and sum(e["child"] == name for e in events) <= MAX_RESTARTS:
                    print(f"run_all: child '{name}' exited with code {p.returncode} at t = {t_plant:.3f} s; "
                          "restarting it", file=sys.stderr, flush=True)
                    children[name] = subprocess.Popen(commands[name], env=child_env(name, args, env),
                                                      preexec_fn=_pdeathsig)
                    if cpu0:  # this child's CPU share counts from its restart
                        cpu0[name] = _cpu_ticks(children[name].pid)
                        cpu0[f"_wall:{name}"] = time.monotonic()
                    ev["action"] = "restarted"
                elif name == "record":
                    print(f"run_all: the recorder exited with code {p.returncode} at t = {t_plant:.3f} s; the "
                          f"graph keeps running. Recover the bag with: python -m dualarm_ros.record --repair "
                          f"{args.record}", file=sys.stderr, flush=True)
                    ev["action"] = "continued without recording"
                    dead[name] = children.pop(name)
                else:
                    ev["action"] = "stopped the graph"
                    failed = (name, p.returncode)
                    break
            if failed:
                break
            if not mon.thread.is_alive():
                failed = ("run_all monitor", "an error (above)")
                break
            js = mon.latest("state")
            if js is not None:
                t_new = _t(js.header.stamp, epoch_ns)
                if t_new != t_plant:
                    last_progress = time.monotonic()
                t_plant = t_new
                if not cpu0:
                    cpu0.update({name: _cpu_ticks(p.pid) for name, p in children.items()})
                    cpu0["_wall"] = time.monotonic()
            if time.monotonic() - last_print >= 1.0:
                last_print = time.monotonic()
                print(progress_line(mon, t_plant, time.monotonic() - wall0), flush=True)
            if t_plant >= args.duration - 1e-9:
                break
            if args.clock == "wall" and time.time_ns() > epoch_ns + (args.duration + 30) * 1e9:
                failed = ("plant", "no progress")
                break
            if (args.clock == "sim" and mon.diag.get("dualarm/plant", (0, "", {}))[1] == "finished"
                    and time.monotonic() - last_progress > 3.0):
                # The plant is done but the monitor missed the last controller state(s): a
                # complete run all the same (the summary covers the ticks it saw).
                print(f"run_all: the plant finished; the monitor's last controller state is t = {t_plant:.3f} s",
                      file=sys.stderr, flush=True)
                break
            if args.clock == "sim" and time.monotonic() - last_progress > SIM_STALL_S:
                plant_msg = mon.diag.get("dualarm/plant", (0, "", {}))[1]
                failed = ("graph", f"no progress for {SIM_STALL_S:g} s of wall time (plant: {plant_msg or '-'})")
                break
    finally:
        cpu = cpu_percent(children, cpu0)
        # The graph first, the recorder last, so it records everything the graph sent.
        killed = stop_children({n: p for n, p in children.items() if n != "record"})
        killed += stop_children({n: p for n, p in children.items() if n == "record"}, timeout=15.0)
        shutil.rmtree(workdir, ignore_errors=True)
    wall = time.monotonic() - wall0
    code = 0
    if failed:
        print(f"run_all: child '{failed[0]}' exited with code {failed[1]}; stopped the others",
              file=sys.stderr, flush=True)
        code = 1
    elif stop["signal"] is not None:
        print(f"run_all: {signal.Signals(stop['signal']).name}: stopped every child", flush=True)
        code = EXIT_INTERRUPTED
    summary = summarize_run(mon, sc, epoch_ns, args, wall)
    summary["cpu_percent"] = cpu
    summary["idle_poll"] = idle_poll is not None
    summary["killed_at_teardown"] = killed
    release(idle_poll)
    summary["child_events"] = [recovery(ev, summary["_arrays"], dt=sc.sim.dt) if ev.get("action") == "restarted"
                               else ev for ev in events]
    for ev in summary["child_events"]:
        if "recovery_time_s" in ev:
            print(f"run_all: {ev['child']} restarted: commanding again {ev['commanding_again_after_s']:.3f} s "
                  f"and tracking within {RECOVERED_M * 1e3:g} mm {ev['recovery_time_s']:.3f} s (plant time) after "
                  "its last command", flush=True)
    if dead:
        code = code or 1
    mon.close()
    try:
        rclpy.try_shutdown()
    except Exception:
        pass
    print_summary(summary)
    if args.output:
        args.output.mkdir(parents=True, exist_ok=True)
        arrays = summary.pop("_arrays")
        np.savez(args.output / "run.npz", **arrays)
        (args.output / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    if not failed and code == 0:
        code, lines = teardown_verdict({n: p.returncode for n, p in children.items()}, killed)
        for line in lines:
            print(line, file=sys.stderr)
    return code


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
        if name in killed:
            lines.append(f"run_all: WARNING: child '{name}' hung while shutting down (its stacks are above) and "
                         "was killed; the run had completed, so its results stand")
        else:
            lines.append(f"run_all: child '{name}' exited with code {rc}")
            code = 1
    return code, lines


MAX_RESTARTS = 5
#: Sim clock: stop with an error when plant time has not advanced for this long (wall s).
SIM_STALL_S = 30.0
#: A restarted controller's pause in the controller-state stream is longer than this (s of
#: plant time; a new process takes about a second), looked for from this long before the
#: monitor noticed the death (s).
DEATH_GAP_S = 0.1
DEATH_LOOKBACK_S = 0.5
#: |e| below which tracking counts as recovered after a restart (m).
RECOVERED_M = 1e-3


def recovery(ev: dict, arrays: dict, dt: float) -> dict:
    """Add to a restart event: when commands resumed and when tracking recovered (plant time).

    The gap is found in the controller-state stream: the first pause longer than
    :data:`DEATH_GAP_S` from shortly before the death was noticed (``died_at_s`` is the
    monitor's plant time then, which can lag the controller's last ticks by tens of ms),
    its last tick before and first tick after, and the first tick from then on after which
    |e| stays below :data:`RECOVERED_M` for 0.1 s.
    """
    ev = dict(ev)
    t, e = arrays["t"], arrays["e"]
    if t.size < 2:
        return ev
    start = int(np.searchsorted(t, ev["died_at_s"] - DEATH_LOOKBACK_S))
    big = np.nonzero(np.diff(t[start:]) > DEATH_GAP_S)[0]
    if not big.size:
        return ev
    j = start + int(big[0])
    t_last = float(t[j])
    i0 = j + 1
    ev["last_command_s"] = t_last
    ev["commanding_again_after_s"] = float(t[i0] - t_last)
    bad = np.hypot(e[:, 0], e[:, 1]) >= RECOVERED_M
    hold = int(round(0.1 / dt))
    for i in range(i0, t.size - hold):
        if not bad[i:i + hold].any():
            ev["recovery_time_s"] = float(t[i] - t_last)
            break
    return ev


def progress_line(mon: Monitor, t_plant: float, wall: float) -> str:
    st = mon.latest("state")
    e = efi = float("nan")
    if st is not None:
        e = math.hypot(st.position[0], st.position[1])
        n = (len(st.position) - 10) // 2  # e_FI entries, then as many torques
        efi = max(abs(v) for v in st.position[10:10 + n]) if n > 0 else float("nan")
    rate = mon.diag.get("dualarm/controller", (0, "", {}))[2].get("rate_hz", "nan")
    level = mon.diag.get("dualarm/plant", (0, "", {}))[1]
    return (f"t = {t_plant:7.3f} s  |e| = {e:9.3e} m  max|e_FI| = {efi:8.3e} N  "
            f"controller {float(rate):7.1f} Hz  plant: {level or '-'}  (wall {wall:6.1f} s)")


def summarize_run(mon: Monitor, sc, epoch_ns: int, args, wall: float) -> dict:
    arrays = collect(mon, epoch_ns, sc.sim.dt, sc.k)
    out = {"clock": args.clock, "duration_s": args.duration, "epoch_ns": epoch_ns, "wall_time_s": wall,
           "wall_s_per_sim_s": wall / max(args.duration, 1e-9), "ticks": int(arrays["t"].size)}
    if arrays["t"].size:
        out.update(summarize(arrays["t"], arrays["e"], arrays["e_FI"], arrays["tau"]))
    ctrl = mon.diag.get("dualarm/controller")
    plant = mon.diag.get("dualarm/plant")
    out["controller_diagnostics"] = ctrl[2] if ctrl else {}
    out["plant_diagnostics"] = plant[2] if plant else {}
    out["_arrays"] = {k: v for k, v in arrays.items()}
    return out


def print_summary(s: dict) -> None:
    print("run_all summary:")
    for key in ("ticks", "mse", "rmse_m", "settling_time_s", "internal_force_error_rms_N",
                "internal_force_error_max_N", "chattering_Nm", "effort_rms_Nm", "wall_s_per_sim_s"):
        if key in s:
            print(f"  {key:28s} {s[key]}")
    c = s.get("controller_diagnostics") or {}
    for key in ("rate_hz", "period_error_ms_p50", "period_error_ms_p99", "period_error_ms_max",
                "compute_ms_p99", "overruns", "missed_ticks", "state_arrival_ms_p50", "state_arrival_ms_p99"):
        if key in c:
            print(f"  controller {key:19s} {c[key]}")
    p = s.get("plant_diagnostics") or {}
    for key in ("latency_ms_p50", "latency_ms_p99", "latency_ms_max", "watchdog_engagements",
                "commands_rejected", "commands_late", "tick_late_ms_p99", "tick_late_ms_max",
                "published_ms_p50", "published_ms_p99"):
        if key in p:
            print(f"  plant {key:22s} {p[key]}")
    sys.stdout.flush()


def _cpu_ticks(pid: int) -> int | None:
    """utime + stime of a process, in clock ticks (None when it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return int(fields[11]) + int(fields[12])


def cpu_percent(children: dict, cpu0: dict) -> dict:
    """CPU share of each child since it started, in percent of one core."""
    now = time.monotonic()
    hz = os.sysconf("SC_CLK_TCK")
    out = {}
    for name, p in children.items():
        elapsed = now - cpu0.get(f"_wall:{name}", cpu0.get("_wall", now))
        a, b = cpu0.get(name), _cpu_ticks(p.pid)
        if a is not None and b is not None and elapsed > 0:
            out[name] = round(100.0 * (b - a) / hz / elapsed, 1)
    return out


def stop_children(children: dict, timeout: float = 5.0) -> list[str]:
    """SIGINT every child, wait, then SIGTERM and SIGKILL the stubborn ones.

    A child still running ``timeout`` s after SIGINT is asked for its threads' stacks
    first (SIGUSR1, :func:`dualarm_ros.common.dump_stacks_on_sigusr1`; they go to its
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


if __name__ == "__main__":
    sys.exit(main())
