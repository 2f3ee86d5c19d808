"""Process set-up for a node: levers, the garbage collector, signals, parent death, main().

A node's process reads its levers once (:mod:`dualarm_ros.runtime.levers`: SCHED_FIFO and
affinity, which run_all asks for, and the benchmark's), applies them, keeps the garbage collector out of the 1 kHz loop, prints its
stacks on SIGUSR1, dies with its launcher, and runs its nodes on one thread
(:func:`run_nodes`, :func:`dualarm_ros.runtime.loop.spin_with_deadlines`).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from pathlib import Path

from . import levers, lifeline, shm_ports, transport
from .arguments import malformed_param_args
from .loop import shutdown_quietly, spin_with_deadlines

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


def apply_levers(lv: levers.Levers, rt_threads: bool = True) -> None:
    """The SCHED_FIFO priority and the CPU affinity of ``lv`` (``DUALARM_RT``, ``DUALARM_CPUS``,
    as ``run_all --rt/--affinity`` set them for a child); silently nothing where not allowed.
    Applied before rclpy starts its threads, so they inherit it; with ``rt_threads`` false
    they do not (:func:`rt_loop_thread_only`)."""
    if lv.rt_priority is not None and rt_threads:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(lv.rt_priority))
        except (OSError, AttributeError, ValueError):
            pass
    if lv.cpus:
        try:
            os.sched_setaffinity(0, set(lv.cpus))
        except (OSError, AttributeError, ValueError):
            pass


def rt_loop_thread_only(rt_priority: int | None) -> None:
    """SCHED_FIFO (``DUALARM_RT``) for the calling thread alone, after rclpy started its
    middleware threads at normal priority: the composed graph (runtime/intra.py), whose loop
    waits on no middleware thread (it sends its samples itself). Its DDS threads (the event
    thread's heartbeats and timers, the receipt of the observers' acknowledgements) then
    never preempt the loop, and compete with the observers instead."""
    if rt_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority + 1))
        except (OSError, AttributeError, ValueError):
            pass


def run_nodes(makers, args=None, executor_factory=None, rt_threads: bool = True) -> int:
    """Create the nodes in one process, spin them on one thread, tear them down.

    One node per process is the default graph; several (``dualarm_ros.nodes.compose``) is what
    a ROS component container does. Returns the process exit code: 0 on Ctrl-C, SIGTERM
    or external shutdown, else the first node's ``exit_code``.
    """
    name = Path(sys.argv[0]).stem or "node"
    try:
        lv = levers.read(os.environ)  # the only reading of the environment's levers
    except ValueError as err:
        return config_error(name, str(err))
    apply_levers(lv, rt_threads)
    dump_stacks_on_sigusr1()
    # SIGINT and SIGTERM set a flag the loop reads (a clean stop, exit code 0); the
    # process also stops when its launcher is gone (lifeline.py).
    lifeline.install(name)
    try:
        transport.apply_loop_transport()  # before rclpy.init: the middleware reads it there
    except transport.TransportError as err:
        say(f"[{name}] {err}")
        return 2
    import rclpy
    from rclpy.executors import ExternalShutdownException

    bad = malformed_param_args(sys.argv if args is None else args)
    if bad:
        return config_error(name, bad)
    shm_ports.clear_before_init(name)
    try:
        rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    except Exception as err:  # a malformed --ros-args (e.g. -p without :=): rcl's parser says why
        return config_error(name, f"the ROS arguments were not understood: {_first_line(err)}")
    if executor_factory is None:
        executor_factory = default_executor(lv.executor)
    nodes = []
    code = 0
    try:
        try:
            for make in makers:
                nodes.append(make())
            check_overrides_declared(nodes)
        except _config_errors() as err:  # evaluated only when something was raised
            # A configuration error is the user's: one line each, exit 2, no traceback.
            code = config_error(name, str(err))
            return code
        executor = executor_factory()
        for node in nodes:
            executor.add_node(node)
        quiet_gc(lv.gc)
        if rt_threads:
            if lv.rt_boost:
                boost_loop_thread()
        else:
            rt_loop_thread_only(lv.rt_priority)
        spin_with_deadlines(rclpy, executor, nodes, wake_early_ns=lv.wake_early_ns, idle_slack_ns=lv.idle_slack_ns)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:  # a node that decides to stop (e.g. refused reference)
        if isinstance(exc.code, str):
            say(exc.code)
        code = exc.code if isinstance(exc.code, int) else (1 if exc.code else 0)
    except Exception:
        # A node that already reported a fatal error and shut down exits with its code.
        if not any(getattr(n, "exit_code", 0) for n in nodes):
            raise
    finally:
        lifeline.say_if_orphaned(name)
        lifeline.arm_grace()  # a teardown that hangs (seen in destroy_node) cannot keep it alive
        for node in nodes:
            code = code or getattr(node, "exit_code", 0)
            stop = getattr(node, "stop", None)
            if stop:
                stop()
            node.destroy_node()
        shutdown_quietly()
    return code


def _config_errors() -> tuple:
    """The exceptions that mean a bad configuration: the schema's and rclpy's parameter errors."""
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException, ParameterException

    from dualarm_sim.errors import ParameterError

    return (ParameterError, ParameterException, InvalidParameterTypeException, InvalidParameterValueException)


def check_overrides_declared(nodes) -> None:
    """Raise ParameterError naming every start-up override no node here declares (misspelt)."""
    from dualarm_sim.errors import ParameterError

    from .parameters import undeclared_overrides

    lines = undeclared_overrides(nodes)
    if lines:
        raise ParameterError("\n".join(lines))


def _first_line(err) -> str:
    text = str(err).strip().splitlines()
    return text[0] if text else type(err).__name__


#: A launcher's file for the child's last words (run_all: launch/children.spawn): the lines
#: :func:`say` prints go there too, so a child that stops during start-up is reported with
#: its reason while its stderr stays the user's own (no pipe through the launcher, which a
#: launcher's death would cut).
ERROR_FILE_ENV = "DUALARM_ERROR_FILE"


def say(line: str) -> None:
    """Print a fatal or configuration line to stderr, and to the launcher's error file."""
    print(line, file=sys.stderr, flush=True)
    path = os.environ.get(ERROR_FILE_ENV)
    if path:
        try:
            with open(path, "a", encoding="utf-8") as f:
                f.write(line + "\n")
        except OSError:
            pass


def config_error(name: str, message: str) -> int:
    """Print a configuration error, one line per problem, prefixed with the process name; 2."""
    for line in message.strip().splitlines() or ["bad configuration"]:
        say(f"[{name}] {line}")
    return 2


def boost_loop_thread() -> None:
    """Under SCHED_FIFO (``run_all --rt``), put this thread one priority above the process's
    DDS threads, which were started at the process's priority: the deadline loop then
    never waits behind a DDS receive. A no-op otherwise (``DUALARM_RT_BOOST=0``, the lever
    :func:`run_nodes` reads, leaves it out).
    """
    try:
        if os.sched_getscheduler(0) == os.SCHED_FIFO:
            prio = os.sched_getparam(0).sched_priority
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(min(prio + 1, os.sched_get_priority_max(os.SCHED_FIFO))))
    except (OSError, AttributeError):
        pass


def quiet_gc(mode: str = "freeze") -> None:
    """Keep Python's cyclic garbage collector out of the 1 kHz loop.

    Everything built at start-up (modules, nodes, the model) is moved out of the
    collector's reach (``gc.freeze``), so a full collection has little to traverse.
    ``mode`` ``off`` (the lever ``DUALARM_GC``) disables the collector altogether (the hot path
    makes no reference cycles, so memory still stays flat), ``default`` leaves it alone;
    measured in ``dualarm_ros.bench``.
    """
    import gc

    if mode == "default":
        return
    gc.collect()
    gc.freeze()
    if mode == "off":
        gc.disable()


def default_executor(choice: str = "single"):
    """The executor class: ``single`` (default) or ``events`` (the lever ``DUALARM_EXECUTOR``).

    It serves only what is rare (parameter services, 1 Hz timers): the 1 kHz streams go
    through :func:`spin_with_deadlines`. This rclpy's EventsExecutor ``spin()`` delivers
    nothing, so ``single`` stays the default.
    """
    from rclpy.executors import SingleThreadedExecutor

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
    say(f"[{node.get_name()}] FATAL: {message}")
    node.exit_code = code
    shutdown_quietly()



try:  # loaded at import, in the parent: a child must not dlopen between fork and exec
    _LIBC = ctypes.CDLL("libc.so.6", use_errno=True)
except OSError:
    _LIBC = None

_PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """``preexec_fn`` for a child process that is not one of ours (a test's helper, a
    baseline): SIGTERM it when its parent dies, whatever kills the parent (SIGKILL
    included; Linux ``prctl(PR_SET_PDEATHSIG)``). Silently nothing where there is no libc.
    Our nodes need no preexec_fn: they watch their launcher themselves
    (:mod:`dualarm_ros.runtime.lifeline`)."""
    if _LIBC is not None:
        _LIBC.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


_PR_SET_NAME = 15


def name_os_thread(name: str) -> None:
    """Give the calling thread ``name`` (at most 15 bytes) in ``/proc/<pid>/task/<tid>/comm``,
    so per-thread CPU (top -H, ``/proc``) says which thread is which; Python leaves every
    thread named after the process. Silently nothing where there is no libc."""
    if _LIBC is not None:
        _LIBC.prctl(_PR_SET_NAME, ctypes.c_char_p(name.encode()[:15]), 0, 0, 0)


def cpu_ticks(pid: int) -> int | None:
    """utime + stime of a process, in clock ticks (``os.sysconf("SC_CLK_TCK")`` a second);
    None when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return int(fields[11]) + int(fields[12])
