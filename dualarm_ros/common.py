"""Plumbing every node shares: parameters from the one schema, names, QoS, time, messages.

Parameters
----------
Every node declares the whole scenario as ROS parameters, generated from
:mod:`dualarm_sim.params`: ``scenario`` (a name in ``config/scenarios`` or a YAML path)
gives the defaults and the number of arms; then ``<section>.<name>`` for every field
(``controller.K_I``, ``sim.dt``, ...) and ``arm<i>.<name>`` per arm, each with a
descriptor holding its description, units, range and source. One params file (with the
``/**:`` wildcard) therefore configures the whole graph, and a value set at run time is
validated by the same dataclasses as in the library.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import os
import signal
import sys
import time
from collections import deque

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from dualarm_sim.errors import ParameterError
from dualarm_sim.params import SECTIONS, ArmParams, Scenario, load_scenario, scenario_from_dict, scenario_to_dict

NS_PER_S = 1_000_000_000

#: 1 kHz streams: reliable (compatible with the default QoS of `ros2 topic echo` and of
#: `ros2 bag record`), keep-last 300 (0.3 s), so a recorder can absorb a stall of the
#: machine (with 100, one bench run with 136 ms of machine stalls lost 89 messages). Not
#: deeper: with 1000, Fast DDS's publish blocks for 0.3-2 ms about every 0.76 s (measured
#: with one bare publisher and subscriber; not with 100 or 300).
QOS_STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=300,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
def qos_reference(graph) -> QoSProfile:
    """Reference windows: reliable and transient-local, deep enough that a late subscriber
    gets every window still ahead of now (horizon / period of them, plus two)."""
    depth = int(math.ceil(graph.reference_horizon / graph.reference_period)) + 2
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: /clock as rosgraph publishes it.
#: Lockstep start: how long every observer must have been matched before the first step (s).
MATCH_SETTLE_S = 0.3

QOS_CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def joint_names(k: int) -> list[str]:
    """``arm<i>_joint<j>`` for every joint of every arm (1-based, like the paper)."""
    return [f"arm{i + 1}_joint{j + 1}" for i in range(k) for j in range(2)]


def internal_force_names(k: int) -> list[str]:
    return [f"arm{i + 1}_f{c}" for i in range(k) for c in ("x", "y")]


# ------------------------------------------------------------------- parameters
def _descriptor(name: str, spec, read_only: bool) -> ParameterDescriptor:
    text = spec.description
    if spec.units:
        text += f" [{spec.units}]"
    text += f"; allowed {spec.range_text()}; source: {spec.source}"
    d = ParameterDescriptor(name=name, description=text, read_only=read_only,
                            additional_constraints=spec.range_text())
    return d


def _declare(node, name: str, value, spec, read_only: bool) -> None:
    d = _descriptor(name, spec, read_only)
    if isinstance(value, tuple):
        if not value:
            node.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY, d)
            return
        value = [float(v) for v in value]
    elif isinstance(value, float) and spec.choices is None:
        d.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if spec.lo is None else float(spec.lo),
            to_value=math.inf if spec.hi is None else float(spec.hi), step=0.0)]
    elif isinstance(value, int) and not isinstance(value, bool) and spec.lo is not None and spec.hi is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=1)]
    node.declare_parameter(name, value, d)


def _fields(cls):
    return [f for f in dataclasses.fields(cls) if "spec" in f.metadata]


def declare_scenario(node, dynamic_sections: tuple[str, ...] = ()) -> Scenario:
    """Declare the scenario's parameters on ``node`` and return the validated Scenario.

    Sections in ``dynamic_sections`` may change at run time (see :class:`ScenarioParameters`);
    all others are read-only.
    """
    node.declare_parameter("scenario", "paper", ParameterDescriptor(
        description="scenario name in config/scenarios or a YAML path; gives the defaults "
                    "and the number of arms", read_only=True))
    node.declare_parameter("method", "fuzzy_smc", ParameterDescriptor(
        description="controller: fuzzy_smc (Zhu et al. 2023) or baseline (adaptive position "
                    "control without friction compensation)", read_only=True,
        additional_constraints="one of 'fuzzy_smc', 'baseline'"))
    base = load_scenario(node.get_parameter("scenario").value)
    data = scenario_to_dict(base)
    for section in SECTIONS:
        for f in _fields(SECTIONS[section]):
            _declare(node, f"{section}.{f.name}", getattr(getattr(base, section), f.name),
                     f.metadata["spec"], section not in dynamic_sections)
    for i, arm in enumerate(base.arms):
        for f in _fields(ArmParams):
            _declare(node, f"arm{i + 1}.{f.name}", getattr(arm, f.name), f.metadata["spec"], True)
    return read_scenario(node, base)


def _value(node, name: str):
    try:
        v = node.get_parameter(name).value
    except ParameterUninitializedException:
        return []
    return list(v) if isinstance(v, (list, tuple)) or hasattr(v, "tolist") else v


def read_scenario(node, base: Scenario, changed: dict | None = None) -> Scenario:
    """The Scenario the node's parameters describe, with ``changed`` (name -> value) applied."""
    changed = changed or {}
    data = scenario_to_dict(base)
    data["method"] = changed.get("method", _value(node, "method"))
    for section in SECTIONS:
        for f in _fields(SECTIONS[section]):
            name = f"{section}.{f.name}"
            data[section][f.name] = changed.get(name, _value(node, name))
    for i in range(base.k):
        for f in _fields(ArmParams):
            name = f"arm{i + 1}.{f.name}"
            data["arms"][i][f.name] = changed.get(name, _value(node, name))
    return scenario_from_dict(data, name=base.name)


class ScenarioParameters:
    """Declares the scenario, validates every run-time change through the schema.

    ``on_change(new_scenario)`` is called after a change was accepted.
    """

    def __init__(self, node, dynamic_sections: tuple[str, ...] = (), on_change=None):
        self.node = node
        self.scenario = declare_scenario(node, dynamic_sections)
        self._base = self.scenario
        self._names = {n for n in node._parameters if "." in n or n == "method"}
        self._pending = None
        self._on_change = on_change
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def _validate(self, params) -> SetParametersResult:
        changed = {p.name: (list(p.value) if isinstance(p.value, (list, tuple)) or hasattr(p.value, "tolist")
                            else p.value) for p in params if p.name in self._names}
        if not changed:
            return SetParametersResult(successful=True)
        try:
            self._pending = read_scenario(self.node, self._base, changed)
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply(self, params) -> None:
        if self._pending is None or not any(p.name in self._names for p in params):
            return
        self.scenario, self._pending = self._pending, None
        if self._on_change is not None:
            self._on_change(self.scenario)


# ------------------------------------------------------------------------- time
def stamp_to_ns(stamp) -> int:
    return stamp.sec * NS_PER_S + stamp.nanosec


def set_stamp(stamp, ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(int(ns), NS_PER_S)


def duration_to_ns(d) -> int:
    return d.sec * NS_PER_S + d.nanosec


def step_ns(dt: float) -> int:
    return int(round(dt * NS_PER_S))


def declare_timing_file(node) -> str:
    """The ``timing_file`` parameter: where the node writes its per-tick timing at exit."""
    node.declare_parameter("timing_file", "", ParameterDescriptor(
        description="write the per-tick timing and publish counts of the whole run to this .npz "
                    "at exit ('' = don't); dualarm_ros.bench reads it", read_only=True))
    return node.get_parameter("timing_file").value


def write_timing(path: str, arrays: dict) -> None:
    """Save ``arrays`` (name -> sequence of numbers) as an .npz, written atomically."""
    import os

    import numpy as np

    if not path:
        return
    tmp = f"{path}.tmp.npz"
    np.savez(tmp, **{k: np.asarray(v) for k, v in arrays.items()})
    os.replace(tmp, path)


class Counter(dict):
    """Per-reason counts of rejected input."""

    def add(self, reason: str) -> None:
        self[reason] = self.get(reason, 0) + 1

    @property
    def total(self) -> int:
        return sum(self.values())


def log_later(node, level: str, text: str) -> None:
    """Log from the 1 kHz path as the node's idle work (:class:`IdleWork`): the first
    warning of a run cost 17 ms inside a plant tick. ``level``: info, warn or error.

    rclpy ties a severity to each calling line ("Logger severity cannot be changed between
    calls"), so each level logs from its own line.
    """
    node.idle.add(lambda: _LOG_AT[level](node.get_logger(), text))


def log_startup(node, text: str) -> None:
    """The node's start-up line, at INFO even under ``--log-level warn``.

    A process's first log line costs 9-25 ms (rcl's logging sets itself up then: 12 ms
    alone, 25 ms inside the plant's idle work at tick 1, where it stalled the loop), and
    every later one about 0.3 ms. Logging this line before the loop starts pays that
    cost outside of it. The logger's level is set back to inherited afterwards.
    """
    from rclpy.logging import LoggingSeverity

    logger = node.get_logger()
    logger.set_level(LoggingSeverity.INFO)
    try:
        logger.info(text)
    finally:
        logger.set_level(LoggingSeverity.UNSET)


def _log_info(logger, text):
    logger.info(text)


def _log_warn(logger, text):
    logger.warn(text)


def _log_error(logger, text):
    logger.error(text)


_LOG_AT = {"info": _log_info, "warn": _log_warn, "error": _log_error}


def status_message(node, status, values: dict, rejected: Counter):
    """A DiagnosticArray of one DiagnosticStatus with ``values`` and the rejected-input
    counts per reason."""
    from diagnostic_msgs.msg import DiagnosticArray, KeyValue

    for reason, n in sorted(rejected.items()):
        values[f"rejected: {reason}"] = str(n)
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


def publish_status(node, pub, status, values: dict, rejected: Counter) -> None:
    """Publish :func:`status_message` on ``pub``."""
    pub.publish(status_message(node, status, values, rejected))


class IdleWork:
    """Work a node does only when its next deadline is far away: jobs in arrival order.

    A job is a callable; if it returns a generator, each ``next()`` is one step, and
    :func:`spin_with_deadlines` runs one step at a time, only while at least
    ``IDLE_SLACK_NS`` remain before the next deadline. So a job that costs 1 ms in all (the
    1 Hz diagnostics: sorting, building and converting a message) never delays a tick,
    provided no single step costs more than the slack. A node that is not spun by
    :func:`spin_with_deadlines` (``attached`` false) runs each job at once.
    """

    def __init__(self):
        self.jobs = deque()      # [key, job], oldest first
        self.keys = set()
        self.since_ns = 0        # when the queue last became non-empty (monotonic)
        self.attached = False
        self._busy = False  # a job that, in a callback, asks for run_all() again: no re-entry

    def add(self, job, key=None) -> None:
        """Queue ``job``; with a ``key`` already queued (the previous 1 Hz diagnostics still
        under way), nothing is added."""
        if key is not None:
            if key in self.keys:
                return
            self.keys.add(key)
        if not self.jobs:
            self.since_ns = time.monotonic_ns()
        self.jobs.append([key, job])
        if not self.attached:
            self.run_all()

    def step(self) -> None:
        """One step of the oldest job (nothing when called from inside a step)."""
        if self._busy:
            return
        self._busy = True
        entry = self.jobs[0]
        key, job = entry
        done = True
        try:
            if inspect.isgenerator(job):
                try:
                    next(job)
                    done = False
                except StopIteration:
                    pass
            else:
                out = job()
                if inspect.isgenerator(out):
                    entry[1] = out
                    done = False
        finally:  # a job that raised is dropped too; the error goes on to the caller
            if done:
                self.jobs.popleft()
                self.keys.discard(key)
                self.since_ns = time.monotonic_ns()
            self._busy = False

    def urgent(self, now_ns: int) -> bool:
        """Whether the queue has waited longer than ``IDLE_MAX_WAIT_NS`` for a step."""
        return bool(self.jobs) and now_ns - self.since_ns > IDLE_MAX_WAIT_NS

    def run_all(self) -> None:
        while self.jobs and not self._busy:
            self.step()


def recent(samples, n: int = 1000) -> list:
    """The newest ``n`` entries of a deque, newest first: what the 1 Hz diagnostics summarise.

    (Sorting a whole run's samples each second stalled the 1 kHz loop for tens of ms.)
    """
    import itertools

    return list(itertools.islice(reversed(samples), n))


def sent_counts(pairs) -> dict:
    """``{"sent: <topic>": "<n>"}`` for (publisher, messages sent) pairs: what a recorder
    compares its per-topic counts with."""
    return {f"sent: {pub.topic_name}": str(n) for pub, n in pairs}


def finite(values) -> bool:
    for v in values:
        if not math.isfinite(v):
            return False
    return True


# ------------------------------------------------------------------------- main
def run_node(make_node, args=None, executor_factory=None) -> int:
    """Create, spin and tear down one node, like ros2/examples' ``main``.

    Returns the process exit code: 0 on Ctrl-C, SIGTERM or external shutdown.
    """
    return run_nodes([make_node], args, executor_factory)


def dump_stacks_on_sigusr1() -> None:
    """SIGUSR1 prints every thread's Python stack to stderr (faulthandler), and the process
    goes on: how run_all shows where a child that does not stop is stuck."""
    import faulthandler

    faulthandler.register(signal.SIGUSR1, all_threads=True)


def apply_levers_from_env() -> None:
    """``DUALARM_RT=<priority>`` (SCHED_FIFO) and ``DUALARM_CPUS=<i,j,...>`` (affinity), as
    ``run_all --rt/--affinity`` set them for a child; silently nothing where not allowed.
    Applied before rclpy starts its threads, so they inherit it."""
    rt = os.environ.get("DUALARM_RT")
    if rt:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(rt)))
        except (OSError, AttributeError, ValueError):
            pass
    cpus = os.environ.get("DUALARM_CPUS")
    if cpus:
        try:
            os.sched_setaffinity(0, {int(c) for c in cpus.split(",")})
        except (OSError, AttributeError, ValueError):
            pass


def run_nodes(makers, args=None, executor_factory=None) -> int:
    """Create the nodes in one process, spin them on one thread, tear them down.

    One node per process is the default graph; several (``dualarm_ros.compose``) is what
    a ROS component container does. Returns the process exit code: 0 on Ctrl-C, SIGTERM
    or external shutdown, else the first node's ``exit_code``.
    """
    apply_levers_from_env()
    dump_stacks_on_sigusr1()
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=args)
    if executor_factory is None:
        executor_factory = default_executor()
    # SIGTERM behaves like Ctrl-C: a clean shutdown, exit code 0.
    signal.signal(signal.SIGTERM, lambda *_: shutdown_quietly())
    nodes = []
    code = 0
    try:
        for make in makers:
            nodes.append(make())
        executor = executor_factory()
        for node in nodes:
            executor.add_node(node)
        quiet_gc()
        boost_loop_thread()
        spin_with_deadlines(rclpy, executor, nodes)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:  # a node that decides to stop (e.g. refused reference)
        code = int(exc.code or 0)
    except Exception:
        # A node that already reported a fatal error and shut down exits with its code.
        if not any(getattr(n, "exit_code", 0) for n in nodes):
            raise
    finally:
        for node in nodes:
            code = code or getattr(node, "exit_code", 0)
            stop = getattr(node, "stop", None)
            if stop:
                stop()
            node.destroy_node()
        shutdown_quietly()
    return code


def boost_loop_thread() -> None:
    """Under SCHED_FIFO (``run_all --rt``), put this thread one priority above the process's
    DDS threads, which were started at the process's priority: the deadline loop then
    never waits behind a DDS receive. A no-op otherwise (``DUALARM_RT_BOOST=0`` turns it off).
    """
    if os.environ.get("DUALARM_RT_BOOST", "1") == "0":
        return
    try:
        if os.sched_getscheduler(0) == os.SCHED_FIFO:
            prio = os.sched_getparam(0).sched_priority
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(min(prio + 1, os.sched_get_priority_max(os.SCHED_FIFO))))
    except (OSError, AttributeError):
        pass


def quiet_gc() -> None:
    """Keep Python's cyclic garbage collector out of the 1 kHz loop.

    Everything built at start-up (modules, nodes, the model) is moved out of the
    collector's reach (``gc.freeze``), so a full collection has little to traverse.
    ``DUALARM_GC=off`` disables the collector altogether (the hot path makes no
    reference cycles, so memory still stays flat), ``default`` leaves it alone; measured
    in ``dualarm_ros.bench``.
    """
    import gc
    import os

    mode = os.environ.get("DUALARM_GC", "freeze")
    if mode == "default":
        return
    gc.collect()
    gc.freeze()
    if mode == "off":
        gc.disable()


def shutdown_quietly() -> None:
    """rclpy.try_shutdown, tolerant of a signal handler that shut down concurrently."""
    import rclpy

    try:
        rclpy.try_shutdown()
    except Exception:  # "rcl_shutdown already called": someone else won the race
        pass


def default_executor():
    """The executor class: ``DUALARM_EXECUTOR=single`` (default) or ``events``.

    It serves only what is rare (parameter services, 1 Hz timers): the 1 kHz streams go
    through :func:`spin_with_deadlines`. This rclpy's EventsExecutor ``spin()`` delivers
    nothing, so ``single`` stays the default.
    """
    import os

    from rclpy.executors import SingleThreadedExecutor

    choice = os.environ.get("DUALARM_EXECUTOR", "single")
    if choice == "events":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor
        except ImportError:  # older rclpy: fall back silently
            pass
    return SingleThreadedExecutor


def fatal(node, message: str, code: int = 2) -> None:
    """Log an error, mark the exit code and shut the process down."""
    import rclpy

    node.get_logger().fatal(message)
    print(f"[{node.get_name()}] FATAL: {message}", file=sys.stderr, flush=True)
    node.exit_code = code
    shutdown_quietly()


class DeadlineLoop:
    """A drift-free periodic schedule on wall time: tick k is due at ``epoch_ns + k * period_ns + phase_ns``.

    :func:`spin_with_deadlines` fires it between draining the node's subscriptions.

    With ``catch_up`` (the plant: its time must advance one period per period) missed
    ticks run back to back; otherwise (the controller) they are skipped and counted.
    ``not_before()``, if given, may hold a tick back past its deadline: it returns a wall
    time (ns) before which the tick must not fire, or 0 (the plant's paced catch-up).
    """

    def __init__(self, epoch_ns: int, period_ns: int, phase_ns: int, tick, name: str = "deadline",
                 catch_up: bool = False, first_tick: int | None = None, not_before=None):
        self.epoch_ns, self.period_ns, self.phase_ns = epoch_ns, period_ns, phase_ns
        self.tick = tick
        self.not_before = not_before
        self.held = False  # whether next_deadline_ns() returned a not_before() hold
        self.name = name
        self.catch_up = catch_up
        self.missed = 0
        if first_tick is None:
            first_tick = max(0, (time.time_ns() - epoch_ns - phase_ns) // period_ns + 1)
        self.k = first_tick
        self.stopped = False

    def next_deadline_ns(self) -> int:
        due = self.epoch_ns + self.k * self.period_ns + self.phase_ns
        self.held = False
        if self.not_before is not None:
            hold = self.not_before()
            if hold > due:
                self.held = True
                return hold
        return due

    def fire(self) -> None:
        """Run the due tick (the caller has slept to its deadline), then schedule the next."""
        self.tick(self.k, time.time_ns())
        self.k += 1
        if self.catch_up:
            return
        # The newest tick whose deadline has passed: a tick that is only late fires (late);
        # only ticks whose successor is also due are skipped.
        late = (time.time_ns() - self.epoch_ns - self.phase_ns) // self.period_ns
        if late > self.k:
            self.missed += late - self.k
            self.k = late

    def stop(self) -> None:
        self.stopped = True


def spin_with_deadlines(rclpy, executor, nodes, keep_going=None, shutdown: bool = True) -> None:
    """One thread does everything: the 1 kHz streams, the nodes' deadlines, and the rest.

    rclpy's executors cost about 200 µs of Python per received message on this machine
    (a new wait set, a generator and a task per callback), which at three 1 kHz streams
    is most of a core and made the deadline loop miss ticks. So the nodes'
    subscriptions go into one persistent rcl wait set, waited on in C (GIL released)
    with the timeout set to the next deadline; every ready subscription is drained with
    ``take_message`` and its callback called directly. The executor still serves what
    is rare (1 Hz timers, parameter services, the lockstep watch): ``spin_once(0)`` about
    every ``EXECUTOR_EVERY_NS``, when the next deadline is far enough away.
    Deadlines (``node.loop``, a :class:`DeadlineLoop`) fire in time order across nodes.

    ``keep_going()`` (if given) is asked every iteration; ``shutdown`` says whether to
    shut the context down on the way out (a node's process does; run_all's monitor not).
    """
    import contextlib

    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    subs = [sub for node in nodes for sub in node.subscriptions]
    drained = [node.after_drain for node in nodes if callable(getattr(node, "after_drain", None))]
    idles = [node.idle for node in nodes if isinstance(getattr(node, "idle", None), IdleWork)]
    for idle in idles:
        idle.attached = True
    ctx = nodes[0].context
    with contextlib.ExitStack() as stack:
        for sub in subs:
            stack.enter_context(sub.handle)
        stack.enter_context(ctx.handle)
        wait_set = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, 0, ctx.handle)
        table = [(sub.handle, sub.handle.pointer, sub.msg_type, sub.raw, sub.callback,
                  (getattr(node, "rejected", None), f"undecodable message on {sub.topic_name}"))
                 for node in nodes for sub in node.subscriptions]
        handles = [t[0] for t in table]

        def take(timeout_ns: int) -> None:
            """Wait up to ``timeout_ns`` for input, take what is ready, then run the hooks."""
            wait_set.clear_entities()
            for h in handles:
                wait_set.add_subscription(h)
            wait_set.wait(timeout_ns)
            if _drain(table, wait_set.get_ready_entities("subscription")):
                for hook in drained:
                    hook()

        next_exec = 0
        try:
            while ctx.ok() and (keep_going is None or keep_going()):
                now = time.time_ns()
                due = None
                first = None
                for node in nodes:
                    loop = getattr(node, "loop", None)
                    if loop is not None and not loop.stopped:
                        d = loop.next_deadline_ns()
                        if due is None or d < due:
                            due, first = d, loop
                if first is not None and first.held:
                    # A tick held back past its deadline (the plant waiting for a command
                    # while it catches up): wait for messages until the hold ends, since the
                    # awaited message ends it; no early wake-up and spin, no idle work.
                    if due <= now:
                        first.fire()
                        continue
                    if table:
                        take(due - now)
                    else:
                        time.sleep((due - now) / NS_PER_S)
                    continue
                if first is not None and due - now <= WAKE_EARLY_NS:
                    # Close to the deadline: take what has arrived (a state that came just
                    # before the tick), then spin the last stretch (waking from a wait is
                    # ~0.1 ms late here, a spin is on time) and fire.
                    if table:
                        take(0)
                    while time.time_ns() < due:
                        pass
                    first.fire()
                    continue
                timeout = EXECUTOR_EVERY_NS if due is None else due - now - WAKE_EARLY_NS
                if timeout > IDLE_SLACK_NS // 2 and idles:
                    # Half the slack will do for a queue that has waited too long (several
                    # nodes in one process leave little room between their deadlines).
                    busy = next((idle for idle in idles if idle.jobs and (
                        timeout > IDLE_SLACK_NS or idle.urgent(time.monotonic_ns()))), None)
                    if busy is not None:
                        busy.step()
                        continue
                if now >= next_exec and timeout > EXECUTOR_SLACK_NS:
                    executor.spin_once(timeout_sec=0.0)
                    next_exec = now + EXECUTOR_EVERY_NS
                    continue
                timeout = min(timeout, MAX_WAIT_NS)
                if not table:
                    time.sleep(timeout / NS_PER_S)
                    continue
                take(timeout)
        except Exception:
            if ctx.ok():
                raise
            # Ctrl-C or SIGTERM shut the context down mid-tick: a clean stop, not an error.
        finally:
            for idle in idles:
                idle.attached = False
            if shutdown:
                shutdown_quietly()


def _drain(table, ready) -> bool:
    """Take the messages of every ready subscription and call its callback.

    At most ``MAX_TAKE`` per subscription per pass: a flood on one topic (a rogue
    publisher at 10 kHz) then cannot hold the thread past a deadline; the rest waits in
    the subscription's queue for the next pass. Returns whether anything was ready (then
    the nodes' ``after_drain()`` hooks run: a node sees the whole pass before it acts).
    """
    if not ready:
        return False
    for h, ptr, msg_type, raw, cb, (rejected, reason) in table:
        if ptr in ready:
            for _ in range(MAX_TAKE):
                try:
                    got = h.take_message(msg_type, raw)
                except (RuntimeError, UnicodeDecodeError, ValueError):
                    # Bytes that do not convert (seen when a publisher is SIGKILLed mid-write):
                    # rejected and counted like any malformed input; the node keeps running.
                    if rejected is not None:
                        rejected.add(reason)
                    continue
                if got is None:
                    break
                cb(got[0])
    return True


MAX_TAKE = 8


#: How often the executor serves timers and services, and how much slack before the next
#: deadline it needs (a spin_once costs ~0.1-0.3 ms here).
EXECUTOR_EVERY_NS = 20_000_000
EXECUTOR_SLACK_NS = 600_000
#: A step of a node's IdleWork runs only with this much time left before the next deadline
#: (a step costs up to ~0.2 ms here).
IDLE_SLACK_NS = int(os.environ.get("DUALARM_IDLE_SLACK_US", "400")) * 1000
#: ... or half that, once the oldest queued job has waited this long.
IDLE_MAX_WAIT_NS = 20_000_000
#: The longest single wait. A message occasionally fails to wake a waiting rcl wait set
#: here and is only seen by the next wait (measured: lockstep runs that took 20-120 ms per
#: step when the wait lasted up to the 20 ms executor period); with deadlines every 1 ms
#: the wall clock never waits longer anyway.
MAX_WAIT_NS = 1_000_000
#: Wake this long before a deadline and spin the rest (measured wake-up lateness of an rcl
#: wait on this machine: ~0.09 ms median, 0.36 ms p99).
WAKE_EARLY_NS = int(os.environ.get("DUALARM_WAKE_EARLY_US", "150")) * 1000
