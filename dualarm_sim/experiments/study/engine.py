"""The engine: a study's runs on Dask distributed, local by default.

- Local (the default): an embedded :class:`distributed.LocalCluster` with one worker
  process per core (``workers``), one thread each, no dashboard, listening on
  127.0.0.1 only, over TLS with credentials made for the run (:mod:`.security`); Dask's
  plain HTTP servers answer the health check only (:data:`HTTP_ROUTES`). Its
  processes start with SIGINT ignored, so Ctrl-C reaches the study alone, which cancels
  the rest and keeps what is done.
- A cluster (``scheduler``): a running ``dask scheduler`` with ``dask worker`` processes
  on any machines that have this project installed; the same runs, the same rows. Its
  address and credentials are checked first (:func:`.security.scheduler_security`).

Runs go out in batches of a few (:func:`run_batch`, one task each: the per-task overhead
of a few milliseconds stays small beside a run's 0.1-1 s), and rows come back through
:func:`distributed.as_completed` in the order they finish. A worker lost mid-study loses
nothing: the scheduler reruns the tasks it held (its ``allowed-failures``, default 3); a
task that killed that many workers comes back as ``error`` rows, and the study goes on.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import signal
import uuid
from typing import Callable, Iterator

from dualarm_sim.errors import DualarmError, needs_extra
from dualarm_sim.params.scenario import Scenario
from dualarm_sim.experiments.study.results import error_rows, run_one
from dualarm_sim.experiments.study.security import local_security, scheduler_security

#: The only HTTP routes the embedded cluster serves (plain HTTP on loopback: nothing to read).
HTTP_ROUTES = ("distributed.http.health",)
#: Seconds to wait for a scheduler given by ``--scheduler`` before giving up.
CONNECT_TIMEOUT = 5.0
#: At most this many runs per task.
MAX_BATCH = 4


class EngineError(DualarmError):
    """The engine cannot start: dask missing, a scheduler unreachable, workers unable to run."""


def run_batch(base: Scenario, items: list[tuple[int, dict]]) -> list[dict]:
    """One task: the rows of ``items`` (run index, overrides), simulated in turn on a worker."""
    return [run_one(base, run, overrides) for run, overrides in items]


def probe() -> dict:
    """Run on every worker before the study: the project imports there, and the plant's
    kernels are loaded (or compiled) now rather than inside the first run's wall time."""
    from dualarm_sim import jit
    from dualarm_sim.params.scenario import load_scenario
    from dualarm_sim.simulation.simulator import simulate

    simulate(load_scenario("paper").with_overrides({"sim.duration": 0.01}))
    return {"pid": os.getpid(), "compiled": jit.ENABLED}


def batch_size(n_runs: int, threads: int) -> int:
    """Runs per task: a few, but at least four tasks per worker thread so the load spreads.

    >>> batch_size(1000, 2), batch_size(24, 2), batch_size(3, 8)
    (4, 3, 1)
    """
    return max(1, min(MAX_BATCH, math.ceil(n_runs / (4 * max(1, threads)))))


def available() -> bool:
    """Whether dask.distributed (the ``study`` extra) is installed."""
    import importlib.util

    return importlib.util.find_spec("distributed") is not None


def execute_here(base: Scenario, todo: list[tuple[int, dict]], batch: int,
                 on_rows: Callable[[list[dict]], None]) -> int:
    """Run ``todo`` in this process, one batch after another, without Dask: the same rows
    as on a cluster, on one core. Returns 0 (no run is ever cancelled here)."""
    for i in range(0, len(todo), batch):
        on_rows(run_batch(base, todo[i:i + batch]))
    return 0


def _distributed():
    try:
        import distributed
    except ImportError as err:
        raise EngineError(needs_extra("a study's engine (dask.distributed)", "study")
                          + f" ({err}); a single run, --run N, needs no extra") from None
    return distributed


def cluster_security(scheduler: str, tls=(None, None, None), insecure: bool = False):
    """How to reach ``scheduler`` (:func:`.security.scheduler_security` with the TLS files
    ``tls``: CA, certificate, key), checked before anything starts: ``(Security, line to print or None)``."""
    _distributed()
    return scheduler_security(scheduler, *tls, insecure=insecure)


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while worker processes start: they inherit it (Python keeps an
    ignored SIGINT), so Ctrl-C does not print a traceback from every worker."""
    try:
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread: nothing to shield
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


@contextlib.contextmanager
def connect(scheduler: str | None = None, workers: int | None = None,
            timeout: float = CONNECT_TIMEOUT, security=None) -> Iterator:
    """A :class:`distributed.Client`: on ``scheduler``, or on a new local cluster.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler, e.g. ``tcp://10.0.0.5:8786``.
    workers : int, optional
        Local worker processes (default: one per core).
    timeout : float
        Seconds to reach ``scheduler`` (s).
    security : distributed.Security, optional
        How to reach ``scheduler`` (default: :func:`.security.scheduler_security` of it,
        which refuses plain TCP off this host). The local cluster makes its own.

    Raises
    ------
    EngineError
        One line: the scheduler cannot be reached, or the workers cannot run the project.
    SecurityError
        One line: ``scheduler`` and ``security`` would let others run code, or are incomplete.
    """
    distributed = _distributed()
    if scheduler and security is None:
        security = scheduler_security(scheduler)[0]
    # The study says in one line what the client's logs would say as tracebacks (a
    # scheduler gone: the runs it cancelled; an unreachable one: EngineError).
    log = logging.getLogger("distributed")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        with _client(distributed, scheduler, workers, timeout, security) as client:
            try:
                client.run(probe)
            except Exception as err:  # noqa: BLE001  whatever the workers raise, one line
                raise EngineError(f"the Dask workers at {client.scheduler.address} cannot run the simulation "
                                  f"({type(err).__name__}: {' '.join(str(err).split())[:200]}); allowed "
                                  f"workers started from an environment with this project installed") from None
            yield client
    finally:
        log.setLevel(level)


@contextlib.contextmanager
def _client(distributed, scheduler, workers, timeout, security) -> Iterator:
    if scheduler:
        try:
            client = distributed.Client(scheduler, timeout=f"{timeout}s", set_as_default=False, security=security)
        except Exception as err:  # noqa: BLE001  refused TLS comes back as anything from OSError to AssertionError
            raise EngineError(f"--scheduler {scheduler}: cannot connect within {timeout:g} s "
                              f"({type(err).__name__}: {' '.join(str(err).split())[:200]}); allowed the "
                              f"address of a running `dask scheduler` (tls://HOST:8786 with the cluster's "
                              f"credentials, or tcp://127.0.0.1:8786)") from None
        with client:
            yield client
        return
    security = local_security()
    # Tasks, results and every connection among the cluster's processes go over TLS. Dask's
    # HTTP servers (scheduler and workers) cannot take the run's credentials and always start:
    # on a free loopback port each, with the health check alone (no logs, call stacks or task
    # names for other local users to read). The worker processes inherit this configuration.
    http_routes = {"distributed.scheduler.http.routes": list(HTTP_ROUTES),
                   "distributed.worker.http.routes": list(HTTP_ROUTES)}
    import dask.config  # a dependency of distributed

    with _sigint_ignored(), dask.config.set(http_routes):
        cluster = distributed.LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                           processes=True, dashboard_address=None, host="127.0.0.1",
                                           scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                           silence_logs=logging.CRITICAL, security=security)
    with cluster, distributed.Client(cluster, set_as_default=False, security=security) as client:
        yield client


def threads(client) -> int:
    """The worker threads the scheduler has now."""
    return sum(client.nthreads().values())


def execute(client, base: Scenario, todo: list[tuple[int, dict]], batch: int,
            on_rows: Callable[[list[dict]], None]) -> int:
    """Run ``todo`` on ``client`` in batches; call ``on_rows`` with each batch's rows as it
    finishes (a failed task gives ``error`` rows). Return the number of runs cancelled by
    the cluster (its scheduler or the connection to it gone): they have no row, so the next
    invocation runs them. On any exception, including KeyboardInterrupt, the runs not done
    are cancelled before it propagates."""
    distributed = _distributed()
    tag = uuid.uuid4().hex[:8]
    futures = {}
    for i in range(0, len(todo), batch):
        chunk = todo[i:i + batch]
        fut = client.submit(run_batch, base, chunk, pure=False, key=f"dualarm-study-{tag}-run-{chunk[0][0]}")
        futures[fut] = chunk
    cancelled = 0
    try:
        for fut, result in distributed.as_completed(futures, loop=client.loop, with_results=True,
                                                      raise_errors=False):
            chunk = futures.pop(fut)
            if fut.status == "finished":
                rows = result
            elif fut.status == "cancelled":
                cancelled += len(chunk)
                continue
            else:
                exc = result[1] if isinstance(result, tuple) and len(result) == 3 else result
                rows = error_rows(chunk, f"the task failed on the cluster: {type(exc).__name__}: "
                                         f"{' '.join(str(exc).split())[:300]}")
            on_rows(rows)
            fut.release()
    finally:
        if futures:
            client.cancel(list(futures))
    return cancelled
