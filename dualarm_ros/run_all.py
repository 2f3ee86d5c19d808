"""Start the whole graph as processes: ``python -m dualarm_ros.run_all [options]``.

Starts ``plant``, ``controller`` and ``reference`` (and, with ``--record DIR``, the
recorder) as child processes of ``sys.executable``, prints a progress line about once a
second (plant time, tracking error, internal-force error, controller rate), and at the
end a summary with the same metrics as ``dualarm_sim`` (``dualarm_sim.analysis.metrics``).

- ``--clock wall`` (default): real time. All nodes share one epoch (plant time 0 on the
  wall clock), chosen a moment after start-up.
- ``--clock sim``: lockstep. The plant publishes ``/clock``, every node runs with
  ``use_sim_time``, and the plant advances one period per command: deterministic, and as
  fast as the CPU allows.

On the wall clock, the 1 kHz processes run SCHED_FIFO (``--rt``, default on) and, with
``--idle-poll``, run_all holds the kernel's PM QoS request that keeps idle CPUs polling
(:mod:`dualarm_ros.runtime.pm_qos`), each where the OS allows it and silently not otherwise.

DDS discovery stays on loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) unless
``--discovery subnet`` is given. Ctrl-C or SIGTERM stops every child cleanly.

Before anything starts, the scenario, the ``--params-file`` and every ``--set`` are checked
against the one schema (:mod:`dualarm_sim.params.scenario`), and ``--record DIR`` must be a new or
empty, writable directory: each error is one line naming the parameter, its value, units
and allowed range (a misspelt name gets the nearest valid names), and run_all exits with
code 2. A child that dies makes the launcher stop the others and exit non-zero, naming
the child, its exit code and the lines it reported; during start-up that includes the
recorder, which the lockstep plant would otherwise wait for.
``--output DIR`` (default: a new ``out/run_all/<date>_<time>``, :func:`dualarm_sim.cli.output_dir`) gets
``summary.json``, the collected arrays (``run.npz``) and the paper's figures of the run
(``fig3_position_tracking.png`` ..., :func:`run_figures`),
and with ``--foxglove`` the scenario's Foxglove layout (``foxglove_layout.json``, written before start);
with ``--timing DIR`` as well, the summary also has the internal-force error over the
ticks whose command arrived in time and the counts of late and held ticks, from the
plant's timing file (:func:`dualarm_ros.launch.monitor.command_timing`).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

from dualarm_sim.cli import command

from .bag.metadata import RUN_INFO_ENV
from .launch.command_line import build_parser, discovery_warning, run_info
from .launch.preflight import check_before_start
from .launch.children import (NODES, OBSERVERS, child_env, lower_priority, build_env, collected_path, compose_command, cpu_percent,
                              death_report, finish_tees, node_command, recover_bag, spawn, stop_children,
                              teardown_verdict)
from .launch.monitor import RECOVERED_M, Monitor, load_plant_timing, plant_sim_time, plant_time, recovery
from .launch.summary import explain_holds, print_summary, progress_line, summarize_run
from .runtime.pm_qos import hold_idle_poll, release
from .runtime import lifeline
from .runtime.lifeline import lifeline_for_children
from .runtime.process import cpu_ticks
from .runtime.shm_ports import clear_before_init
from dualarm_sim import json_text

EXIT_INTERRUPTED = 130


@command
def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    warning = discovery_warning(args)
    if warning:
        print(warning, file=sys.stderr, flush=True)
    if args.compose is None:
        args.compose = not args.restart

    sc, limit, errors = check_before_start(args)
    if errors:  # before anything starts: one line each, exit 2
        for line in errors:
            print(f"run_all: {line}", file=sys.stderr, flush=True)
        return 2
    if args.timing:
        args.timing.mkdir(parents=True, exist_ok=True)
    # The plant writes its whole-run counts (holds, late and rejected commands) here at exit,
    # with or without --timing: the verdict comes from them, not from 1 Hz reports.
    args.counts_dir = None if args.timing else Path(tempfile.mkdtemp(prefix="dualarm_counts_"))
    if args.compose and args.clock == "wall":  # the composed graph runs them compiled (children.node_params)
        warm_kernels(sc)
    if args.foxglove is not None:
        from .foxglove.layout import LAYOUT_FILE, text

        (args.output / LAYOUT_FILE).write_text(text(sc))
        print(f"run_all: the Foxglove layout of this scenario: {(args.output / LAYOUT_FILE).resolve()} "
              "(Layouts, Import from file)", flush=True)
    env = build_env(args)
    # The children watch this pipe and stop when it closes: when run_all dies, however.
    lifeline_fd, lifeline_env = lifeline_for_children()
    env.update(lifeline_env)
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID",
                                           "FASTRTPS_DEFAULT_PROFILES_FILE") if k in env})
    epoch_ns = 0 if args.clock == "sim" else time.time_ns() + int(args.startup * 1e9)
    # Held by this process until it exits (the children's loops benefit; nothing persists).
    idle_poll = hold_idle_poll() if args.clock == "wall" and args.idle_poll else None
    children: dict[str, subprocess.Popen] = {}
    lifeline.route_signals()  # SIGINT, SIGTERM: stop every child, then exit

    names = ["graph"] if args.compose else list(NODES)
    if args.viz and (not args.compose or args.clock == "wall"):
        names.append("viz")
    if args.record:
        names.append("record")
    if args.foxglove is not None:
        names.append("foxglove")
    wall0 = time.monotonic()
    started_ns = time.time_ns()  # a timing file older than this is not this run's
    failed = None
    workdir = Path(tempfile.mkdtemp(prefix="dualarm_run_all_"))
    cpu0 = {}  # CPU ticks per child once the loop runs (start-up excluded)
    commands: dict[str, list[str]] = {}
    events: list[dict] = []  # children that died and what run_all did about it
    dead: dict[str, subprocess.Popen] = {}
    collected = None  # where the composed graph writes the states it collected (sim clock)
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
            if name == "foxglove":
                cmd = [sys.executable, "-m", "dualarm_ros.foxglove", "--port", str(args.foxglove),
                       "--host", args.foxglove_host] + [f"--allow-origin={o}" for o in args.foxglove_allow_origin] + \
                      (["--read-only"] if args.foxglove_read_only else []) + ["--ros-args"] + \
                      (["-p", "use_sim_time:=true"] if args.clock == "sim" else []) + \
                      ([] if args.verbose else ["--log-level", "warn"])
            commands[name] = cmd
            child = child_env(name, args, env)
            if name == "record":  # what ran, for the bag's metadata (custom_data "dualarm.run")
                child[RUN_INFO_ENV] = json.dumps(run_info(args))
            children[name] = spawn(cmd, child, (lifeline_fd,))
            if name in OBSERVERS and args.clock == "wall":  # on the sim clock the graph waits for them
                lower_priority(children[name].pid)
        # The monitor comes up while the children import (their start-up is the longer; the
        # lockstep plant waits for the monitor's subscriptions in any case).
        import rclpy

        clear_before_init("run_all")
        rclpy.init(args=["--ros-args", "--log-level", "warn"],
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        # The composed graph collects the states in its own process.
        here = not args.compose
        mon = Monitor(sc.k, args.clock == "sim", collect=here)
        if args.clock == "wall":
            lower_priority(os.getpid(), threads=True)  # the monitor is an observer too
        collected = None if here else collected_path(workdir)
        dt = sc.sim.dt
        last_print = time.monotonic()
        print(f"run_all: {', '.join(names)} on ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')}, "
              f"discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}, clock {args.clock}, "
              f"{args.duration:g} s{', idle CPUs polling (PM QoS)' if idle_poll is not None else ''}", flush=True)
        t_plant = 0.0
        last_progress = time.monotonic() + args.startup + 30.0  # start-up and discovery first
        while not lifeline.stop_requested():
            mon.spin_for(0.1)
            for name, p in list(children.items()):
                if p.poll() is None:
                    continue
                ev = {"child": name, "exit_code": p.returncode, "died_at_s": t_plant}
                events.append(ev)
                if name in args.restart and sum(e["child"] == name for e in events) <= MAX_RESTARTS:
                    print(f"run_all: child '{name}' exited with code {p.returncode} at t = {t_plant:.3f} s; "
                          "restarting it", file=sys.stderr, flush=True)
                    children[name] = spawn(commands[name], child_env(name, args, env), (lifeline_fd,))
                    if cpu0:  # this child's CPU share counts from its restart
                        cpu0[name] = cpu_ticks(children[name].pid)
                        cpu0[f"_wall:{name}"] = time.monotonic()
                    ev["action"] = "restarted"
                elif not cpu0:
                    # During start-up a dead child is a failed start (the lockstep plant would
                    # wait for its subscriptions): stop with its reason, do not wait.
                    ev["action"] = "stopped the graph"
                    failed = death_report(name, p, " during start-up")
                    break
                elif name == "record":
                    print(f"run_all: the recorder exited with code {p.returncode} at t = {t_plant:.3f} s; the "
                          f"graph keeps running. Recover the bag with: python -m dualarm_ros.record --repair "
                          f"{args.record}", file=sys.stderr, flush=True)
                    ev["action"] = "continued without recording"
                    dead[name] = children.pop(name)
                elif name == "foxglove":
                    print(f"run_all: the Foxglove bridge exited with code {p.returncode} at t = {t_plant:.3f} s; "
                          "the graph keeps running", file=sys.stderr, flush=True)
                    ev["action"] = "continued without the Foxglove bridge"
                    dead[name] = children.pop(name)
                else:
                    ev["action"] = "stopped the graph"
                    failed = death_report(name, p)
                    break
            if failed:
                break
            if not mon.thread.is_alive():
                failed = "run_all's monitor failed with the error above"
                break
            js = mon.latest("state")
            if js is not None or collected is not None:
                # plant time of the newest state, or the plant's own (1 Hz and at its end)
                t_new = plant_time(js.header.stamp, epoch_ns) if js is not None else plant_sim_time(mon)
                if t_new != t_plant:
                    last_progress = time.monotonic()
                t_plant = t_new
                if not cpu0 and (js is not None or t_plant > 0):
                    cpu0.update({name: cpu_ticks(p.pid) for name, p in children.items()})
                    cpu0["run_all"] = cpu_ticks(os.getpid())  # the monitor: an observer too
                    cpu0["_wall"] = time.monotonic()
            if time.monotonic() - last_print >= 1.0:
                last_print = time.monotonic()
                print(progress_line(mon, t_plant, time.monotonic() - wall0), flush=True)
            if t_plant >= args.duration - 1e-9:
                break
            if args.clock == "wall" and time.time_ns() > epoch_ns + (args.duration + 30) * 1e9:
                failed = (f"the plant made no progress: plant time {t_plant:.3f} s, {args.duration + 30:g} s "
                          "after the run should have started")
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
                failed = (f"the graph made no progress for {SIM_STALL_S:g} s of wall time at plant time "
                          f"{t_plant:.3f} s (plant: {plant_msg or '-'})")
                break
    finally:
        cpu = cpu_percent(dict(children, run_all=SimpleNamespace(pid=os.getpid())), cpu0)
        # The graph first, the recorder last, so it records everything the graph sent.
        killed = stop_children({n: p for n, p in children.items() if n != "record"})
        killed += stop_children({n: p for n, p in children.items() if n == "record"}, timeout=15.0)
        finish_tees(list(children.values()) + list(dead.values()))
        if "record" in killed and args.record is not None:
            print(recover_bag(args.record), file=sys.stderr, flush=True)
        if collected is not None and not mon.load(collected):
            print("run_all: the graph's process wrote no collected states (it did not stop cleanly); the "
                  "summary has none", file=sys.stderr, flush=True)
        shutil.rmtree(workdir, ignore_errors=True)
    wall = time.monotonic() - wall0
    code = 0
    if failed:
        print(f"run_all: {failed}; stopped the others", file=sys.stderr, flush=True)
        code = 1
    elif lifeline.stop_requested():
        print(f"run_all: {signal.Signals(lifeline.stop_signal()).name}: stopped every child", flush=True)
        code = EXIT_INTERRUPTED
    # The children have stopped: the plant wrote its timing file (--timing) as it exited.
    plant_timing = load_plant_timing(args.timing or args.counts_dir, started_ns)
    if args.counts_dir is not None:
        shutil.rmtree(args.counts_dir, ignore_errors=True)
    if plant_timing is None:
        print("run_all: no plant timing file from this run (the plant did not exit cleanly); "
              "the summary has no in-time figures", file=sys.stderr, flush=True)
    summary = summarize_run(mon, sc, epoch_ns, args, wall, plant_timing)
    if limit is not None:
        summary["cpu_limit"] = {"cores": args.cpu_limit, **limit.throttled()}
        limit.leave()
    summary["cpu_percent"] = cpu
    summary["idle_poll"] = idle_poll is not None
    summary["killed_at_teardown"] = killed
    release(idle_poll)
    summary["child_events"] = [recovery(ev, summary["_arrays"][0], dt=sc.sim.dt) if ev.get("action") == "restarted"
                               else ev for ev in events]
    explain_holds(summary)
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
    print_summary(summary, last_line=False)
    args.output.mkdir(parents=True, exist_ok=True)
    arrays, objects = summary.pop("_arrays")
    arrays.save(args.output / "run.npz", **objects)
    if args.figures:
        summary["outputs"]["files"] += run_figures(args.output, sc, arrays, args.clock)
    if not failed and code == 0:
        code, lines = teardown_verdict({n: p.returncode for n, p in children.items()}, killed)
        for line in lines:
            print(line, file=sys.stderr)
        if code and summary.get("verdict") in ("OK", "WARN"):  # the run was fine, its teardown not
            summary["verdict"] = "ERROR"
            summary["verdict_line"] = (summary["verdict_line"].split("; ", 1)[0]
                                       + f"; ERROR at teardown: {'; '.join(lines) or f'exit code {code}'}")
    if code == 0 and summary.get("verdict") == "ERROR":  # a collapse, an unexplained hold: not a success
        code = 1
    (args.output / "summary.json").write_text(json_text.dumps(summary, indent=2) + "\n")
    print(summary["verdict_line"], flush=True)  # "run_all: outputs in DIR; OK: ..." (launch/summary.verdict)
    return code


def run_figures(out: Path, sc, arrays, clock: str) -> list[str]:
    """Figs. 3-4 and one internal-force figure per arm of the collected ``arrays`` (a
    :class:`~dualarm_sim.analysis.run_arrays.RunArrays`; x and F_Id rebuilt from the scenario's
    reference), beside the summary in ``out``; the names written. Without matplotlib, one
    line that names the extra, and no figure."""
    if not arrays.size:
        return []
    from dualarm_sim.reference.trajectory import Reference

    try:
        from dualarm_sim.drawing.figures import figure_info, paper_figures
    except ImportError as err:
        print(f"run_all: no figures ({err})", file=sys.stderr)
        return []
    runs = {f"{clock} clock": arrays.with_reference(Reference(sc.reference))}
    return [p.name for p in paper_figures(runs, out, figure_info(sc, f"{clock} clock (ROS graph)"))]


def warm_kernels(sc) -> None:
    """Compile the nodes' kernels into the disk cache before any node starts (with
    ``graph.compiled_kernels`` and numba): the first run of a checkout takes a few seconds
    for it, which inside a node would come out of the start-up allowance; later runs load
    the cache (about 0.5 s here)."""
    from dualarm_sim import jit

    if not jit.ENABLED:
        return
    from dualarm_sim.control.controllers import make_controller
    from dualarm_sim.model.chain import MultiArmSystem

    t0 = time.monotonic()
    MultiArmSystem.from_scenario(sc, compiled=True).warm_up(tuple(float(v) for v in sc.initial.x))
    try:
        make_controller(sc, compiled=True).model.warm_up()
    except Exception:  # a reference point the arms cannot hold: the node loads them itself
        pass
    if time.monotonic() - t0 > 2.0:
        print(f"run_all: compiled the plant's kernels in {time.monotonic() - t0:.1f} s (cached for later runs)",
              flush=True)


MAX_RESTARTS = 5
#: Sim clock: stop with an error when plant time has not advanced for this long (wall s).
SIM_STALL_S = 30.0


if __name__ == "__main__":
    sys.exit(main())
