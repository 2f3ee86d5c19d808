"""``dualarm-study SPEC -o DIR`` (``python -m dualarm_sim.study``): run a study, resume it, or rerun one run.

The output directory (default ``out/study/<study name>``) holds

- ``study.json``: the spec, the resolved base scenario and their fingerprint; a spec that
  differs from it is refused (one line) unless ``--overwrite``, which starts over;
- ``journal.jsonl``: the finished rows, appended per batch (:class:`~.results.Journal`);
  running the same command again skips the runs in it;
- ``results.parquet``, ``summary.json``, ``summary.md`` and the figures, written from
  the journal at the end, and also after Ctrl-C (all but the figures).

``--run N`` simulates run N alone, in this process, and writes its metrics (``metrics.json``)
and the paper-style figures (:mod:`dualarm_sim.drawing.figures`) to ``-o DIR`` (default
``<the study's directory>/run<N>``), which must be new or empty unless ``--overwrite``.
A directory is never written over silently (:func:`dualarm_sim.cli.claim`): a study's is
its journal, which running again resumes.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from dualarm_sim import cli
from dualarm_sim.errors import DualarmError, needs_extra
from dualarm_sim.experiments.study import engine
from dualarm_sim.experiments.study.progress import Progress
from dualarm_sim.experiments.study.results import Journal, simulated_seconds, write_parquet
from dualarm_sim.experiments.study.spec import SpecError, StudySpec, bundled_studies, determining, load_spec
from dualarm_sim.experiments.study.summary import markdown, summarize_study

#: The examples at the end of ``--help``.
EXAMPLES = [
    "dualarm-study robustness                      # out/study/robustness; again: resumes",
    "dualarm-study stability_map --scheduler tls://10.0.0.5:8786 --tls-ca-file ca.pem "
    "--tls-cert client.pem --tls-key client.key -o out/map",
    "dualarm-study robustness --run 17             # out/study/robustness/run17",
]
#: What ``--overwrite`` removes from an output directory before it starts over.
OUTPUTS = ("journal.jsonl", "results.parquet", "summary.json", "summary.md", "study.json")


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m dualarm_sim.study``."""
    names = ", ".join(bundled_studies())
    ap = cli.parser("dualarm-study",
                    "Run a study: many simulations of one scenario with parameters drawn or gridded by a "
                    "YAML spec, on every local core or on a Dask cluster; results.parquet, summary.md/json "
                    "and figures in DIR. Running it again resumes.", EXAMPLES)
    ap.add_argument("spec", metavar="SPEC", help=f"a bundled study ({names}) or a spec YAML file")
    cli.add_output(ap, "study", help="the study's directory: its journal, results and figures",
                   default_text="out/study/<study name>; running again resumes it")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, metavar="N",
                    help=f"local worker processes (default: one per core, here {os.cpu_count() or 1}; "
                         f"ignored with --scheduler)")
    ap.add_argument("--scheduler", metavar="ADDRESS", help="run on the Dask cluster of this scheduler: "
                    "tls://HOST:PORT with the cluster's credentials, or tcp://HOST:PORT on loopback (default: "
                    "a local cluster, over TLS with credentials made for the run)")
    for opt, what in (("--tls-ca-file", "the cluster's CA certificate"), ("--tls-cert", "this client's certificate"),
                      ("--tls-key", "this client's private key (if not in --tls-cert's file)")):
        ap.add_argument(opt, type=Path, metavar="FILE", help=f"with a tls:// --scheduler: {what}, PEM "
                        f"(default: Dask's configuration, distributed.comm.tls)")
    ap.add_argument("--insecure", action="store_true", help="allow a plain tcp:// --scheduler off this host "
                    "(anyone who reaches it can run code on its workers and here)")
    ap.add_argument("--connect-timeout", type=float, default=engine.CONNECT_TIMEOUT, metavar="S",
                    help="seconds to reach --scheduler")
    ap.add_argument("--batch", type=int, default=None, metavar="N",
                    help=f"runs per task (default: up to {engine.MAX_BATCH}, at least 4 tasks per worker)")
    ap.add_argument("--runs", metavar="A:B", help="only runs A to B-1 of the study (default: all)")
    ap.add_argument("--run", type=int, default=None, metavar="N",
                    help="simulate run N alone, here, and write its metrics and the paper-style figures")
    ap.add_argument("--force", dest="overwrite", action="store_true", help=argparse.SUPPRESS)  # the old name
    ap.add_argument("--retry-errors", action="store_true", help="run again the runs of status error")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    return ap


def _range(text: str | None, n: int) -> range:
    if text is None:
        return range(n)
    a, sep, b = text.partition(":")
    try:
        lo, hi = int(a or 0), int(b) if b else n
    except ValueError:
        lo = hi = -1
    if not sep or not 0 <= lo < hi <= n:
        raise SpecError([f"--runs = {text!r} is out of range: allowed A:B with 0 <= A < B <= {n} "
                         f"(the study has {n} runs)"])
    return range(lo, hi)


@cli.command
def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    for name, lo in (("workers", 1), ("batch", 1), ("run", 0)):
        v = getattr(args, name)
        if v is not None and v < lo:
            ap.error(f"--{name} = {v} is out of range: allowed >= {lo}")
    if not args.connect_timeout > 0:
        ap.error(f"--connect-timeout = {args.connect_timeout:g} s is out of range: allowed > 0 s")
    tls = (args.tls_ca_file, args.tls_cert, args.tls_key)
    if args.scheduler is None and any(f is not None for f in tls):
        ap.error("--tls-ca-file, --tls-cert and --tls-key are for a --scheduler: the local cluster makes its own")
    try:
        if args.scheduler:
            args.security, note = engine.cluster_security(args.scheduler, tls, args.insecure)
            if note:
                print(f"study: {note}", file=sys.stderr, flush=True)
        spec = load_spec(args.spec)
        out = args.output if args.output is not None else cli.OUTPUT_ROOT / "study" / spec.name
        if args.run is not None:
            spec.overrides(args.run)  # a run the study has not: refused before any directory is made
            where = cli.claim(args.output if args.output is not None else out / f"run{args.run}", args.overwrite)
            return run_alone(spec, args.spec, args.run, where)
        return run_study(spec, args, out)
    except SpecError as err:
        for line in err.problems:
            print(f"study: {line}", file=sys.stderr)
        return 2
    except DualarmError as err:
        print(f"study: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("study: interrupted", file=sys.stderr)
        return 130


def check_directory(spec: StudySpec, spec_arg: str, out: Path, force: bool) -> None:
    """Make ``out`` the directory of ``spec``'s study: new or empty, the same study (resume),
    or, with ``force`` (``--overwrite``), another's cleared. Raises DualarmError otherwise."""
    meta = out / "study.json"
    if not meta.is_file():
        cli.claim(out, force)  # new or empty: nothing of another run is written over
    meta = out / "study.json"
    mine = {"fingerprint": spec.fingerprint(), "name": spec.name, "spec_file": str(spec_arg), "spec": spec.raw}
    if meta.is_file():
        try:
            theirs = json.loads(meta.read_text())
        except ValueError:
            theirs = {}
        if theirs.get("fingerprint") != mine["fingerprint"]:
            if not force:
                old, new = determining(theirs.get("spec") or {}), determining(spec.raw)
                keys = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
                what = f"differs in {', '.join(keys)}" if keys else "has another base scenario"
                raise DualarmError(f"--output {out}: holds the study {theirs.get('name', '?')!r} of another spec "
                                   f"({what}); allowed the same spec to resume, --overwrite to start over, or "
                                   f"another --output")
            for name in OUTPUTS:
                (out / name).unlink(missing_ok=True)
            for png in list(out.glob("param_*.png")) + list(out.glob("map_*.png")):
                png.unlink()  # the figures of the other study
    meta.write_text(json.dumps(mine, indent=2) + "\n")  # the latest name, description and maps


def run_study(spec: StudySpec, args, out: Path) -> int:
    """Run (or resume) the study into ``out``; write its results; 0, 130 after Ctrl-C, 1 when
    the cluster cancelled runs."""
    check_directory(spec, args.spec, out, args.overwrite)
    journal = Journal(out / "journal.jsonl")
    done = journal.read()
    if args.retry_errors:
        done = {r: row for r, row in done.items() if row.get("status") != "error"}
    wanted = _range(args.runs, spec.n_runs)
    todo = [(r, spec.overrides(r)) for r in wanted if r not in done]
    here = bool(todo) and not args.scheduler and not engine.available()
    if here:  # the study extra is missing: one line, and the runs still run, on one core
        print(f"study: {needs_extra('local workers (dask.distributed)', 'study')}; running the runs in this "
              f"process, one at a time", file=sys.stderr, flush=True)
    where = (f"the cluster at {args.scheduler}" if args.scheduler else "one core, in this process" if here
             else f"{args.workers} local workers")
    print(f"study {spec.name}: {spec.n_runs} runs of {spec.duration:g} s ({spec.n_grid} grid points x "
          f"{spec.samples} samples); {len(wanted) - len(todo)} of {len(wanted)} done, {len(todo)} to run on "
          f"{where}", flush=True)
    t0 = time.monotonic()
    interrupted, cancelled = False, 0
    if todo:
        progress = None

        def begin():  # the bar from the first run on: an engine that cannot start prints none
            nonlocal progress
            progress = Progress(len(wanted), done=len(wanted) - len(todo))
            progress.update(0, 0.0)

        def on_rows(rows):
            journal.append(rows)
            progress.update(len(rows), sum(simulated_seconds(r, spec.duration) for r in rows))

        try:
            if here:
                begin()
                engine.execute_here(spec.base, todo, args.batch or 1, on_rows)
            else:
                with engine.connect(args.scheduler, args.workers, args.connect_timeout,
                                    getattr(args, "security", None)) as client:
                    batch = args.batch or engine.batch_size(len(todo), engine.threads(client))
                    begin()
                    cancelled = engine.execute(client, spec.base, todo, batch, on_rows)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            if progress is not None:
                progress.close()
    wall = time.monotonic() - t0
    rows = list(journal.read().values())
    try:
        write_parquet(rows, spec.names, out / "results.parquet")
    except ImportError:  # pyarrow (the study extra) missing: the journal, summary and figures still stand
        print(f"study: no results.parquet: {needs_extra('results.parquet (pyarrow)', 'study')}; "
              f"the rows are in journal.jsonl", file=sys.stderr)
    summary = summarize_study(spec, rows, args.spec, str(out), wall if todo else None)
    figures = [] if (interrupted or args.no_figures) else _figures(spec, rows, summary, out)
    summary["figures"] = figures
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    (out / "summary.md").write_text(markdown(summary, figures))
    r = summary["runs"]
    print(f"study {spec.name}: {r['done']} of {r['total']} runs done ({r['ok']} ok, {r['diverged']} diverged, "
          f"{r['error']} error)" + (f" in {wall:.1f} s" if todo else ""))
    if interrupted:
        print(f"study: interrupted; run the same command again to resume ({r['total'] - r['done']} runs left)",
              file=sys.stderr)
    if cancelled:
        print(f"study: the cluster cancelled {cancelled} runs (its scheduler, or the connection to it, went "
              f"away); run the same command again to run them", file=sys.stderr)
    print(cli.wrote("study", out))
    return 130 if interrupted else 1 if cancelled else 0


def _figures(spec, rows, summary, out: Path) -> list[str]:
    try:
        from dualarm_sim.experiments.study.plots import write_figures
    except ImportError as err:  # a broken matplotlib: the tables still stand
        print(f"study: no figures ({err})", file=sys.stderr)
        return []
    return write_figures(spec, rows, summary, out)


def run_alone(spec: StudySpec, spec_arg: str, run: int, out: Path) -> int:
    """Simulate run ``run`` here; write ``metrics.json`` and the paper-style figures to ``out``."""
    from dualarm_sim.analysis.metrics import summarize_result
    from dualarm_sim.simulation.simulator import run_scenario

    overrides = spec.overrides(run)
    sc = spec.base.with_overrides(overrides).replace(name=f"{spec.name} run {run}")
    try:
        res = run_scenario(sc)
    except Exception as err:  # noqa: BLE001  the run's error, as its row records it
        print(f"study {spec.name} run {run}: error: {type(err).__name__}: {err}", file=sys.stderr)
        return 1
    metrics = summarize_result(res)
    record = {"study": spec.name, "spec_file": str(spec_arg), "run": run, "overrides": overrides,
              "status": "diverged" if metrics["diverged"] else "ok", "metrics": metrics}
    (out / "metrics.json").write_text(json.dumps(record, indent=2, default=list) + "\n")
    if res.t.size:
        try:
            from dualarm_sim.drawing.figures import figure_info, paper_figures
        except ImportError as err:   # matplotlib missing: the metrics still stand
            print(f"study: no figures ({err})", file=sys.stderr)
        else:
            from dualarm_sim.analysis.run_arrays import RunArrays

            info = figure_info(sc, "offline simulation", source=f"{spec_arg} run {run}")
            paper_figures({f"run {run}": RunArrays.from_result(res)}, out, info)
    vals = ", ".join(f"{k} = {v}" for k, v in overrides.items())
    print(f"study {spec.name} run {run}: {vals}")
    print(f"  status {record['status']}" + (f" at {metrics['diverged_at_s']:.4f} s: {metrics['cause']}"
                                           if metrics["diverged"] else ""))
    for key in ("mse", "settling_time_s", "internal_force_error_rms_N", "internal_force_error_max_N",
                "chattering_Nm", "effort_rms_Nm", "wall_time_s"):
        print(f"  {key:28s} {metrics[key]}")
    print(cli.wrote("study", out))
    return 0

