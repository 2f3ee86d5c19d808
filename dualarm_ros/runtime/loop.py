"""The deadline loop: one thread per process waits on its inputs and fires its ticks.

:class:`DeadlineLoop` is a node's drift-free schedule; :func:`spin_with_deadlines` runs
every node of a process on one thread: it waits on a persistent rcl wait set
(:mod:`dualarm_ros.runtime.rcl`) with the timeout set to the next deadline, drains what is
ready, fires deadlines in time order, and fits the executor (parameters, 1 Hz timers) and
the nodes' idle work (:mod:`dualarm_ros.runtime.idle`) into the slack between ticks.
"""

from __future__ import annotations

import contextlib
import time

from .idle import IDLE_SLACK_NS, IdleWork
from .lifeline import stop_requested
from .rcl import SourceTaker, SubscriptionWaitSet, clock_subscription, taker
from .stamps import NS_PER_S

def shutdown_quietly() -> None:
    """rclpy.try_shutdown, tolerant of a signal handler that shut down concurrently."""
    import rclpy

    try:
        rclpy.try_shutdown()
    except Exception:  # "rcl_shutdown already called": someone else won the race
        pass


class DeadlineLoop:
    """A drift-free periodic schedule on wall time: tick k is due at ``epoch_ns + k * period_ns + phase_ns``.

    :func:`spin_with_deadlines` fires it between draining the node's subscriptions.

    With ``catch_up`` (the plant: its time must advance one period per period) missed
    ticks run back to back; otherwise (the controller) they are skipped and counted.
    ``not_before()``, if given, may hold a tick back past its deadline: it returns a wall
    time (ns) before which the tick must not fire, or 0 (the plant's paced catch-up).

    ``spin_ns``: how long before its deadline the loop stops waiting and spins (None: the
    process's, :func:`spin_with_deadlines`' ``wake_early_ns``, by default
    :data:`WAKE_EARLY_NS`), so the tick fires on time for a reader in another process.
    0 for a loop no other process waits on (the composed graph, :mod:`.intra`): it sleeps
    to the deadline and fires when it wakes, a few tens of µs late, with no CPU spent spinning.
    """

    def __init__(self, epoch_ns: int, period_ns: int, phase_ns: int, tick, name: str = "deadline",
                 catch_up: bool = False, first_tick: int | None = None, not_before=None,
                 spin_ns: int | None = None):
        self.epoch_ns, self.period_ns, self.phase_ns = epoch_ns, period_ns, phase_ns
        self.spin_ns = spin_ns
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


def spin_with_deadlines(rclpy, executor, nodes, keep_going=None, shutdown: bool = True,
                        wake_early_ns: int | None = None, idle_slack_ns: int | None = None,
                        stoppable: bool = True) -> None:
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
    A node may ask for longer waits and a slower executor (:func:`loop_limits`).

    The loop ends when the context shuts down, when the process is asked to stop
    (:func:`dualarm_ros.runtime.lifeline.stop_requested`: a signal, or the launcher gone),
    or when ``keep_going()`` (if given, asked every iteration) says so; ``shutdown`` says whether to
    shut the context down on the way out (a node's process does; run_all's monitor not), and
    ``stoppable`` whether a stop request ends it (run_all's monitor spins on through the
    teardown that run_all's own stop request starts, until ``keep_going()`` says no).
    ``wake_early_ns`` is the spin before a deadline of every loop that sets none
    (``DeadlineLoop(spin_ns=None)``; default :data:`WAKE_EARLY_NS`), ``idle_slack_ns`` the
    slack a step of idle work needs (default :data:`~dualarm_ros.runtime.idle.IDLE_SLACK_NS`):
    the process passes its levers
    (:mod:`dualarm_ros.runtime.levers`).
    """
    # /clock (use_sim_time) is left to the executor and to refresh_sim_time(): in lockstep it
    # comes every step, and a wake-up plus a Python callback per step in every node that
    # follows it cost more than the step itself (rcl.clock_subscription).
    wake_early_ns = WAKE_EARLY_NS if wake_early_ns is None else wake_early_ns
    stopped = stop_requested if stoppable else (lambda: False)
    idle_slack_ns = IDLE_SLACK_NS if idle_slack_ns is None else idle_slack_ns
    clocks = {id(c) for c in (clock_subscription(node) for node in nodes) if c is not None}
    # A node's polled subscriptions (``node.polled_subscriptions``) are taken by the node
    # itself, on its own deadline (the viz node takes the newest state 30 times a second):
    # neither the wait set nor the executor touches them.
    polled = [sub for node in nodes for sub in getattr(node, "polled_subscriptions", ())]
    clocks |= {id(sub) for sub in polled}
    subs = [sub for node in nodes for sub in node.subscriptions if id(sub) not in clocks]
    drained = [node.after_drain for node in nodes if callable(getattr(node, "after_drain", None))]
    max_wait, executor_every = loop_limits(nodes)
    idles = [node.idle for node in nodes if isinstance(getattr(node, "idle", None), IdleWork)]
    for idle in idles:
        idle.attached = True
    ctx = nodes[0].context
    with contextlib.ExitStack() as stack:
        for sub in subs:
            stack.enter_context(sub.handle)
        stack.enter_context(ctx.handle)
        wait_set = SubscriptionWaitSet([sub.handle for sub in subs], ctx.handle)
        table = [(_taker(sub, getattr(node, "source_gates", {}).get(sub)), sub.handle.pointer, sub.msg_type,
                  sub.raw, sub.callback, (getattr(node, "rejected", None), f"undecodable message on {sub.topic_name}"))
                 for node in nodes for sub in node.subscriptions if id(sub) not in clocks]
        for sub in subs + polled:
            # Served here only: the executor would take their messages without the gates.
            sub.callback_group = LOOP_ONLY

        def take(timeout_ns: int) -> None:
            """Wait up to ``timeout_ns`` for input, take what is ready, then run the hooks."""
            if _drain(table, wait_set.wait(timeout_ns)):
                for hook in drained:
                    hook()

        next_exec = 0
        try:
            while ctx.ok() and not stopped() and (keep_going is None or keep_going()):
                now = time.time_ns()
                due = None
                first = None
                for node in nodes:
                    loop = getattr(node, "loop", None)
                    if loop is not None and not loop.stopped:
                        d = loop.next_deadline_ns()
                        if due is None or d < due:
                            due, first = d, loop
                spin_ns = None if first is None else (wake_early_ns if first.spin_ns is None else first.spin_ns)
                if first is not None and due <= now and now >= next_exec + BEHIND_EXECUTOR_GRACE_NS:
                    # Behind the deadline for long (a starved machine, a long catch-up): the
                    # branches below would fire tick after tick and never reach the executor,
                    # and the node's diagnostics and parameter services would fall silent for
                    # the whole catch-up. They get a turn every EXECUTOR_EVERY_COMPOSED_NS.
                    executor.spin_once(timeout_sec=0.0)
                    next_exec = now + EXECUTOR_EVERY_COMPOSED_NS - BEHIND_EXECUTOR_GRACE_NS
                    urgent = next((idle for idle in idles if idle.urgent(time.monotonic_ns())), None)
                    if urgent is not None:
                        urgent.step()
                    continue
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
                if first is not None and spin_ns == 0 and due <= now:
                    # A loop no other process waits on, behind its deadline (a stalled or
                    # starved machine: it catches up tick by tick). What is rare still runs
                    # at its own pace between the ticks, or the diagnostics and parameter
                    # services would wait for the whole catch-up.
                    if now >= next_exec:
                        executor.spin_once(timeout_sec=0.0)
                        next_exec = now + EXECUTOR_EVERY_COMPOSED_NS
                    else:
                        urgent = next((idle for idle in idles if idle.urgent(time.monotonic_ns())), None)
                        if urgent is not None:
                            urgent.step()
                    first.fire()
                    continue
                if first is not None and due - now <= spin_ns:
                    # Close to the deadline: take what has arrived (a state that came just
                    # before the tick), then spin the last stretch (waking from a wait is
                    # ~0.1 ms late here, a spin is on time) and fire.
                    if table:
                        take(0)
                    while time.time_ns() < due:
                        pass
                    first.fire()
                    continue
                timeout = EXECUTOR_EVERY_NS if due is None else due - now - spin_ns
                # A loop no other process waits on (spin_ns 0: the composed graph) may start
                # its tick a little late, so what is rare runs whenever it is due; a loop that
                # another process waits on keeps the slack for it.
                exact = first is None or spin_ns > 0
                if idles and (timeout > idle_slack_ns // 2 or not exact):
                    # Half the slack will do for a queue that has waited too long (several
                    # nodes in one process leave little room between their deadlines).
                    busy = next((idle for idle in idles if idle.jobs and (
                        timeout > idle_slack_ns or not exact or idle.urgent(time.monotonic_ns()))), None)
                    if busy is not None:
                        busy.step()
                        continue
                if now >= next_exec and (timeout > EXECUTOR_SLACK_NS or not exact):
                    executor.spin_once(timeout_sec=0.0)
                    next_exec = now + (executor_every if executor_every is not None else
                                       EXECUTOR_EVERY_NS if exact and first is not None else EXECUTOR_EVERY_COMPOSED_NS)
                    continue
                # Without deadlines (run_all's monitor) nothing is due: wait longer.
                timeout = min(timeout, max_wait if max_wait is not None else
                              MAX_WAIT_NS if first is not None else IDLE_WAIT_NS)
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


def loop_limits(nodes) -> tuple[int | None, int | None]:
    """``(longest single wait, executor period)`` in ns that every node of a loop asks for.

    The shortest any node asks for (``node.max_wait_ns``, ``node.executor_every_ns``), or
    None when some node asks nothing: the loop then keeps its own defaults
    (:data:`MAX_WAIT_NS` between deadlines, :data:`IDLE_WAIT_NS` without), so a process
    with a 1 kHz node in it runs exactly as it would without the attributes. The viz node
    alone on the wall clock asks for longer waits: it has nothing to take between its 30 Hz
    deadlines.

    >>> class Node: pass
    >>> slow = Node(); slow.max_wait_ns, slow.executor_every_ns = 33_000_000, 250_000_000
    >>> loop_limits([slow]), loop_limits([slow, Node()])
    ((33000000, 250000000), (None, None))
    """
    def asked(attr):
        values = [getattr(node, attr, None) for node in nodes]
        return None if not values or None in values else min(values)

    return asked("max_wait_ns"), asked("executor_every_ns")


def _drain(table, ready) -> bool:
    """Take the messages of every ready subscription and call its callback.

    At most ``MAX_TAKE`` per subscription per pass: a flood on one topic (a rogue
    publisher at 10 kHz) then cannot hold the thread past a deadline; the rest waits in
    the subscription's queue for the next pass. Returns whether anything was ready (then
    the nodes' ``after_drain()`` hooks run: a node sees the whole pass before it acts).
    """
    if not ready:
        return False
    for take, ptr, msg_type, raw, cb, (rejected, reason) in table:
        if ptr in ready:
            for _ in range(MAX_TAKE):
                try:
                    got = take(msg_type, raw)
                except (RuntimeError, UnicodeDecodeError, ValueError):
                    # Bytes that do not convert (seen when a publisher is SIGKILLed mid-write):
                    # rejected and counted like any malformed input; the node keeps running.
                    if rejected is not None:
                        rejected.add(reason)
                    continue
                if got is None:
                    break
                if got is SKIP:
                    continue
                cb(got[0])
    return True


MAX_TAKE = 8

#: What a gated take returns for a message its gate rejected (counted there).
SKIP = ("skip", None)


class _LoopOnly:
    """A callback group the executor never serves (``can_execute`` is false): the loop's
    subscriptions are drained by :func:`spin_with_deadlines` alone."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass

    def has_entity(self, entity) -> bool:
        return True

    def add_entity(self, entity) -> None:
        pass


LOOP_ONLY = _LoopOnly()


def _taker(sub, gate):
    """``take(msg_type, raw) -> (message, info) | SKIP | None`` for one subscription: rclpy's
    own take, or, for a subscription behind a :class:`~dualarm_ros.runtime.sources.SourceGate`,
    one that reads the writer's GID and asks the gate first."""
    if gate is None:
        return taker(sub.handle)
    from rclpy.serialization import deserialize_message

    st = SourceTaker(sub.handle)
    take, admit, mono = st.take, gate.admit, time.monotonic_ns

    def gated(msg_type, raw):
        data = take()
        if data is None:
            return None
        if not admit(st.gid, mono()):
            return SKIP
        return (data if raw else deserialize_message(data, msg_type)), None

    gated.source_taker = st  # keeps its buffer alive with the closure
    return gated


#: How often the executor serves timers and services, and how much slack before the next
#: deadline it needs (a spin_once costs ~0.1-0.3 ms here).
EXECUTOR_EVERY_NS = 20_000_000


EXECUTOR_SLACK_NS = 600_000

#: How far past its turn the executor may fall while a loop is behind its deadlines before
#: it is served anyway, ahead of the next overdue tick (then about every
#: :data:`EXECUTOR_EVERY_COMPOSED_NS`).
BEHIND_EXECUTOR_GRACE_NS = 80_000_000

#: How often the executor runs beside a loop no other process waits on (the composed
#: graph): one ``spin_once`` over its four nodes' services and timers cost about 3 ms of
#: Python here, so 50 a second was 7 % of a core; parameter calls are answered within
#: this long.
EXECUTOR_EVERY_COMPOSED_NS = 100_000_000


#: The longest single wait. A message occasionally fails to wake a waiting rcl wait set
#: here and is only seen by the next wait (measured: lockstep runs that took 20-120 ms per
#: step when the wait lasted up to the 20 ms executor period); with deadlines every 1 ms
#: the wall clock never waits longer anyway. (A node that takes nothing between its
#: deadlines may ask for longer: :func:`loop_limits`.)
MAX_WAIT_NS = 1_000_000


#: The longest wait of a loop with no deadline at all (run_all's monitor: 1 Hz diagnostics
#: and parameter events), so it does not wake 1000 times a second for nothing.
IDLE_WAIT_NS = 20_000_000


#: Wake this long before a deadline and spin the rest (measured wake-up lateness of an rcl
#: wait on this machine: ~0.09 ms median, 0.36 ms p99). The benchmark's lever
#: ``DUALARM_WAKE_EARLY_US`` (:mod:`.levers`) reaches a loop as ``spin_with_deadlines``'
#: ``wake_early_ns``.
WAKE_EARLY_NS = 150_000

