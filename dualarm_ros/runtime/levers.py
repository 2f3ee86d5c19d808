"""The levers of a node's process: environment variables the benchmark and the launcher set,
read in one place, once.

They change how a process runs, not what it computes, and they are for measuring
(``dualarm_ros.bench``, ``docs/performance.md``) or set by ``run_all`` for its children;
a user's settings are schema parameters instead (``dualarm_sim.params.scenario``). The process that
runs the nodes reads them when it starts (:func:`dualarm_ros.runtime.process.run_nodes`,
the recorder) with :func:`read` and passes each one explicitly to what it tunes. No module
reads them at import.

========================  ========  ====================================================
variable                  default   what it changes
========================  ========  ====================================================
``DUALARM_WAKE_EARLY_US``  150      µs before a deadline the loop stops waiting and spins
                                    (:class:`~dualarm_ros.runtime.loop.DeadlineLoop`)
``DUALARM_IDLE_SLACK_US``  400      µs of slack a step of idle work needs before the next
                                    deadline (:mod:`dualarm_ros.runtime.idle`)
``DUALARM_GC``            freeze    ``freeze``, ``off`` (also disabled) or ``default``
``DUALARM_EXECUTOR``      single    ``single`` or ``events`` (rclpy's EventsExecutor)
``DUALARM_RT_BOOST``      1         ``0``: the loop thread stays at the process's priority
``DUALARM_RT``            (none)    SCHED_FIFO priority (``run_all --rt``)
``DUALARM_CPUS``          (none)    CPU affinity, ``i,j,...`` (``run_all --affinity``)
========================  ========  ====================================================
"""

from __future__ import annotations

from dataclasses import dataclass

#: The variables :func:`read` takes, each read nowhere else.
NAMES = ("DUALARM_WAKE_EARLY_US", "DUALARM_IDLE_SLACK_US", "DUALARM_GC", "DUALARM_EXECUTOR",
         "DUALARM_RT_BOOST", "DUALARM_RT", "DUALARM_CPUS")


@dataclass(frozen=True)
class Levers:
    """What :func:`read` found; the defaults are the graph's own settings."""

    wake_early_ns: int = 150_000
    idle_slack_ns: int = 400_000
    gc: str = "freeze"
    executor: str = "single"
    rt_boost: bool = True
    rt_priority: int | None = None
    cpus: frozenset | None = None


def _microseconds(environ, name: str, default_ns: int) -> int:
    text = environ.get(name)
    if text is None:
        return default_ns
    try:
        return int(text) * 1000
    except ValueError:
        raise ValueError(f"{name} = {text!r}: allowed a whole number of microseconds") from None


def read(environ) -> Levers:
    """The levers in ``environ`` (``os.environ``), defaults where a variable is unset.

    A bad ``DUALARM_RT`` or ``DUALARM_CPUS`` is ignored, as a refused priority or affinity
    is (silently nothing where not allowed); a bad microsecond count raises ValueError.

    >>> read({})
    Levers(wake_early_ns=150000, idle_slack_ns=400000, gc='freeze', executor='single', rt_boost=True, rt_priority=None, cpus=None)
    >>> lv = read({"DUALARM_WAKE_EARLY_US": "250", "DUALARM_GC": "off", "DUALARM_CPUS": "0,1", "DUALARM_RT": "x"})
    >>> lv.wake_early_ns, lv.gc, sorted(lv.cpus), lv.rt_priority
    (250000, 'off', [0, 1], None)
    """
    def whole(name):
        try:
            return int(environ[name]) if environ.get(name) else None
        except ValueError:
            return None

    cpus = None
    if environ.get("DUALARM_CPUS"):
        try:
            cpus = frozenset(int(c) for c in environ["DUALARM_CPUS"].split(","))
        except ValueError:
            cpus = None
    d = Levers()
    return Levers(wake_early_ns=_microseconds(environ, "DUALARM_WAKE_EARLY_US", d.wake_early_ns),
                  idle_slack_ns=_microseconds(environ, "DUALARM_IDLE_SLACK_US", d.idle_slack_ns),
                  gc=environ.get("DUALARM_GC", d.gc), executor=environ.get("DUALARM_EXECUTOR", d.executor),
                  rt_boost=environ.get("DUALARM_RT_BOOST", "1") != "0", rt_priority=whole("DUALARM_RT"), cpus=cpus)
