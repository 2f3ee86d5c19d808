"""Studies (``python -m dualarm_sim.study``): the spec and its errors, the draws, the
journal and resume, error runs, and a real Dask cluster that loses a worker mid-study.

Nothing here depends on timing: the cluster test holds its study at a known point with
token files (``tests/study_gate.py``, preloaded into the workers) and waits for the
journal's rows, with generous upper bounds only. Every process it starts is ended by a
fixture's finalizer.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")
pq = pytest.importorskip("pyarrow.parquet")

from dualarm_sim.experiments.study import Journal, SpecError, load_spec, spec_from_dict  # noqa: E402
from dualarm_sim.experiments.study.cli import main  # noqa: E402
from test_study_security import write_pems  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
GATE = Path(__file__).resolve().parent / "study_gate.py"

#: A small study with every status: K_I = 5 on the paper's law diverges within
#: milliseconds, an initial point out of reach is an error (WorkspaceError), the rest is ok.
SMALL = """\
scenario: paper
duration: 1.2
samples: 2
seed: 7
set: {controller.internal_force: paper}
vary:
  controller.K_I: {grid: [0.5, 5.0]}
  initial.x: {grid: [[1.0, 1.0], [5.0, 5.0]]}
  object.mass: {uniform: [1.5, 2.5]}
"""


def study(*args, cwd=ROOT, timeout=300, **kw):
    return subprocess.run([sys.executable, "-m", "dualarm_sim.experiments.study", *map(str, args)], cwd=cwd, text=True,
                          capture_output=True, timeout=timeout, **kw)


def write(tmp_path, text, name="spec.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def rows_of(path: Path) -> list[dict]:
    rows = pq.read_table(path).to_pylist()
    for r in rows:
        r.pop("wall_time_s")
    return rows


# ----------------------------------------------------------------------- spec and its errors


def test_bundled_studies_load_with_their_run_counts():
    rob = load_spec("robustness")
    assert (rob.n_runs, rob.duration, rob.n_grid) == (1000, 10.0, 1)
    assert rob.base.controller.model_object_mass == 2.0  # the model keeps 2 kg while the plant varies
    smap = load_spec("stability_map")
    assert smap.samples == 1 and smap.n_runs == 2 * 12 * 5
    assert {smap.values(r)["controller.internal_force"] for r in range(smap.n_runs)} == {"paper", "feedforward"}
    assert load_spec("gain_sweep").n_runs == 75
    both = load_spec("robustness_engines")
    assert (both.n_grid, both.n_runs) == (2, 100)
    # the same random plant on each engine: run r and run r + 50 differ in the engine alone
    assert {k: v for k, v in both.values(50).items() if k != "plant.engine"} == \
           {k: v for k, v in both.values(0).items() if k != "plant.engine"}


@pytest.mark.parametrize("text, lines", [
    ("scenario: paper\nduration: 1\nvary:\n  object.mas: {uniform: [1, 4]}\n",
     ["vary.object.mas: object.mas is not a parameter; did you mean object.mass?"]),
    ("scenario: paper\nduration: 1\nvary:\n  controller.K_I: {gird: [1, 2]}\n",
     ["vary.controller.K_I: 'gird' is not a distribution; did you mean grid? (allowed exactly one of grid, "
      "uniform, loguniform, normal, choice)"]),
    ("scenario: paper\nduration: 1\nvary:\n  object.mass: {uniform: [4.0, 1.0]}\n"
     "  controller.k_d: {normal: [50, -1]}\n",
     ["vary.object.mass.uniform = [4.0, 1.0]: lo 4 >= hi 1: allowed lo < hi",
      "vary.controller.k_d.normal = [50, -1]: std -1 is negative: allowed std >= 0"]),
    ("scenario: paper\nduration: 1\nvary:\n  sim.wrench_delay_steps: {grid: [0, 1]}\n"
     "  controller.internal_force: {choice: [paper, ff]}\n",
     ["vary.sim.wrench_delay_steps: sim.wrench_delay_steps = 0 is out of range: allowed [1, 100] periods",
      "vary.controller.internal_force: controller.internal_force = 'ff' is not allowed: one of 'paper', "
      "'instantaneous', 'feedforward'"]),
    ("duration: 0\nsamples: 0\nvary: {}\n",
     ["duration = 0 is out of range: allowed a number > 0 s", "samples = 0 is out of range: allowed an integer >= 1",
      "scenario is missing: a study spec needs scenario, duration, vary"]),
])
def test_each_spec_error_is_one_line_and_exit_2(tmp_path, capsys, text, lines):
    spec = write(tmp_path, text)
    assert main([str(spec), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert sorted(err) == sorted(f"study: {line}" for line in lines)
    assert not (tmp_path / "out").exists(), "nothing runs, nothing is written"


def test_draws_the_schema_refuses_are_counted_and_named(tmp_path):
    """A normal without clipping on a parameter >= 0 draws negative values: refused before running."""
    with pytest.raises(SpecError) as info:
        spec_from_dict({"scenario": "paper", "duration": 1.0, "samples": 200, "seed": 1,
                        "vary": {"friction.viscous": {"normal": [0.1, 0.1]}}})
    [line] = info.value.problems
    assert line.startswith("vary.friction.viscous: ") and " of 200 draws are refused, e.g. friction.viscous = -" in line
    assert "allowed [0, inf)" in line and "min/max" in line
    clipped = spec_from_dict({"scenario": "paper", "duration": 1.0, "samples": 200, "seed": 1,
                              "vary": {"friction.viscous": {"normal": [0.1, 0.1], "min": 0.0}}})
    assert min(clipped.values(r)["friction.viscous"] for r in range(200)) == 0.0


#: The same plant (a 3 kg object, the model's 2 kg) on both engines.
ENGINES = """\
scenario: paper
duration: 1.2
seed: 2
set: {object.mass: 3.0, controller.model_object_mass: 2.0}
vary:
  plant.engine: {grid: [analytic, mujoco]}
"""


def test_a_study_varies_the_engine_like_any_parameter(tmp_path):
    """plant.engine in a grid: each row on its engine, the grasps' give a figure of each, and the
    report's per-parameter table side by side (the rows made in-process, as a worker makes them)."""
    pytest.importorskip("mujoco")
    from dualarm_sim.experiments.study import run_one
    from dualarm_sim.experiments.study.results import write_parquet
    from dualarm_sim.experiments.study.summary import markdown, summarize_study

    spec = load_spec(write(tmp_path, ENGINES))
    made = [run_one(spec.base, r, spec.overrides(r)) for r in range(spec.n_runs)]
    path = write_parquet(made, spec.names, tmp_path / "results.parquet")
    rows = {row["plant.engine"]: row for row in pq.read_table(path).to_pylist()}
    analytic, mujoco = rows["analytic"], rows["mujoco"]
    assert analytic["status"] == mujoco["status"] == "ok"
    assert analytic["constraint_violation_max_m"] == 0.0 and 0.0 < mujoco["constraint_violation_max_m"] < 1e-6
    # the same controller on the same cell: close, but not the same engine
    assert mujoco["mse_x1"] != analytic["mse_x1"]
    assert mujoco["settling_time_s_x1"] == pytest.approx(analytic["settling_time_s_x1"], abs=0.01)
    md = markdown(summarize_study(spec, made, "spec.yaml", str(tmp_path)))
    assert "### `plant.engine`" in md and "| analytic | 1 | 0% |" in md and "| mujoco | 1 | 0% |" in md


def test_a_study_on_mujoco_without_it_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now fails
    with pytest.raises(SpecError) as info:
        spec_from_dict({"scenario": "paper", "duration": 1.0, "vary": {"plant.engine": {"grid": ["analytic", "mujoco"]}}})
    assert info.value.problems == ["plant.engine: plant.engine = 'mujoco' (MuJoCo) needs the mujoco extra, which is "
                                   "not installed: pip install 'dualarm[mujoco]'"]


def test_a_scenario_file_beside_the_spec_is_found(tmp_path):
    (tmp_path / "mine.yaml").write_text((ROOT / "config" / "scenarios" / "paper.yaml").read_text()
                                        .replace("mass: 2.0 ", "mass: 2.5 "))
    spec = load_spec(write(tmp_path, "scenario: mine.yaml\nduration: 1\nvary:\n  controller.K_I: {grid: [1]}\n"))
    assert spec.base.object.mass == 2.5


# ----------------------------------------------------------------------------- the draws


def test_draws_depend_only_on_the_seed_and_the_run_index(tmp_path):
    text = ("scenario: paper\nduration: 1\nsamples: 50\nseed: 3\nvary:\n  sim.wrench_delay_steps: {grid: [1, 2]}\n"
            "  object.mass: {uniform: [1.0, 4.0]}\n  sim.noise_wrench: {loguniform: [0.01, 1.0]}\n"
            "  sim.state_delay_steps: {choice: [0, 1, 2]}\n  friction.coulomb: {normal: [0.1, 0.5], min: 0, max: 0.3}\n")
    a, b = load_spec(write(tmp_path, text)), load_spec(write(tmp_path, text, "again.yaml"))
    forward = [a.overrides(r) for r in range(a.n_runs)]
    backward = [b.overrides(r) for r in reversed(range(b.n_runs))][::-1]
    assert forward == backward and a.n_runs == 100
    assert len({o["sim.seed"] for o in forward}) == 50, "a noise seed per draw"
    # Grid points share the draws (common random numbers); the grid value is what differs.
    assert {k: v for k, v in forward[7].items() if k != "sim.wrench_delay_steps"} == \
           {k: v for k, v in forward[57].items() if k != "sim.wrench_delay_steps"}
    assert (forward[7]["sim.wrench_delay_steps"], forward[57]["sim.wrench_delay_steps"]) == (1, 2)
    masses = [o["object.mass"] for o in forward]
    assert 1.0 <= min(masses) and max(masses) < 4.0 and len(set(masses)) == 50
    assert all(0.01 <= o["sim.noise_wrench"] <= 1.0 for o in forward)
    assert all(0.0 <= o["friction.coulomb"] <= 0.3 for o in forward)
    assert {o["sim.state_delay_steps"] for o in forward} == {0, 1, 2}
    other = load_spec(write(tmp_path, text.replace("seed: 3", "seed: 4"), "other.yaml"))
    assert other.overrides(0) != forward[0]
    # Adding a parameter leaves the others' draws as they were.
    more = load_spec(write(tmp_path, text + "  controller.w: {uniform: [1, 3]}\n", "more.yaml"))
    assert all({k: v for k, v in more.overrides(r).items() if k != "controller.w"} == forward[r] for r in range(10))


def test_an_integer_parameter_takes_rounded_draws():
    spec = spec_from_dict({"scenario": "paper", "duration": 1.0, "samples": 40, "seed": 1,
                           "vary": {"sim.wrench_delay_steps": {"uniform": [1, 4]}}})
    values = {spec.values(r)["sim.wrench_delay_steps"] for r in range(40)}
    assert values <= {1, 2, 3, 4} and len(values) >= 3 and all(isinstance(v, int) for v in values)


# ------------------------------------------------------------- journal, resume, error runs


def test_the_journal_skips_a_torn_last_line_and_cuts_it_before_appending(tmp_path):
    j = Journal(tmp_path / "journal.jsonl")
    j.append([{"run": 0, "status": "ok"}, {"run": 1, "status": "ok"}])
    with j.path.open("a") as fh:
        fh.write('{"run": 2, "sta')  # a crash mid-write
    assert sorted(j.read()) == [0, 1]
    j.append([{"run": 3, "status": "error"}])
    assert sorted(j.read()) == [0, 1, 3]
    assert j.path.read_text().count("\n") == 3


@pytest.mark.slow  # 20-47 s: a whole study, then its resume
def test_a_study_records_every_status_and_resume_skips_the_runs_done(tmp_path):
    spec, out = write(tmp_path, SMALL), tmp_path / "out"
    first = study(spec, "-o", out, "--workers", "1", "--runs", "0:3", "--no-figures")
    assert first.returncode == 0, first.stderr
    assert "0 of 3 done, 3 to run" in first.stdout
    assert len((out / "journal.jsonl").read_text().splitlines()) == 3
    rest = study(spec, "-o", out, "--workers", "1")
    assert rest.returncode == 0, rest.stderr
    assert "3 of 8 done, 5 to run" in rest.stdout
    lines = (out / "journal.jsonl").read_text().splitlines()
    assert sorted(json.loads(x)["run"] for x in lines) == list(range(8)), "each run once"
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["run"] for r in rows] == list(range(8))
    by = {(r["controller.K_I"], tuple(r["initial.x"])): r["status"] for r in rows}
    assert by == {(0.5, (1.0, 1.0)): "ok", (5.0, (1.0, 1.0)): "diverged",
                  (0.5, (5.0, 5.0)): "error", (5.0, (5.0, 5.0)): "error"}
    err = next(r for r in rows if r["status"] == "error")
    assert err["cause"].startswith("WorkspaceError: ") and err["mse_x1"] is None
    div = next(r for r in rows if r["status"] == "diverged")
    assert div["diverged"] and 0.0 < div["diverged_at_s"] < 1.2 and "internal-force error" in div["cause"]
    ok = next(r for r in rows if r["status"] == "ok")
    assert ok["mse_x1"] >= 0.0 and ok["internal_force_error_rms_N"] > 0.0 and ok["seed"] == load_spec(spec).noise_seed(ok["run"])
    # The rerun command of a row simulates the same run: the same metrics, to the bit.
    alone = study(spec, "--run", ok["run"], "-o", tmp_path / "alone")
    assert alone.returncode == 0, alone.stderr
    metrics = json.loads((tmp_path / "alone" / "metrics.json").read_text())["metrics"]
    assert (metrics["mse"], metrics["internal_force_error_rms_N"]) == \
           ([ok["mse_x1"], ok["mse_x2"]], ok["internal_force_error_rms_N"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == {"total": 8, "done": 8, "ok": 2, "diverged": 2, "error": 4}
    assert f"--run {div['run']} -o" in summary["worst"]["diverged_earliest"][0]["command"]
    assert any(p.startswith("map_") for p in summary["figures"]) and (out / summary["figures"][0]).is_file()
    # Once more: nothing left to run, no cluster started, the journal untouched.
    again = study(spec, "-o", out, "--no-figures")
    assert again.returncode == 0 and "8 of 8 done, 0 to run" in again.stdout
    assert (out / "journal.jsonl").read_text().splitlines() == lines
    # A new description or maps shape the report only: still the same study.
    retitled = write(tmp_path, "description: the same runs\nmaps: [[controller.K_I, object.mass]]\n" + SMALL,
                     "retitled.yaml")
    same = study(retitled, "-o", out)
    assert same.returncode == 0 and "8 of 8 done, 0 to run" in same.stdout, same.stderr
    assert json.loads((out / "summary.json").read_text())["figures"] == ["param_controller.K_I.png",
        "param_initial.x.png", "param_object.mass.png", "map_controller.K_I__object.mass.png"]
    # Another spec in the same directory: one line, exit 2; --force starts over.
    other = write(tmp_path, SMALL.replace("seed: 7", "seed: 8"), "other.yaml")
    refused = study(other, "-o", out, "--no-figures", "--runs", "0:1")
    assert refused.returncode == 2 and len(refused.stderr.splitlines()) == 1
    assert "differs in seed" in refused.stderr and "--overwrite" in refused.stderr
    forced = study(other, "-o", out, "--no-figures", "--runs", "0:1", "--workers", "1", "--overwrite")
    assert forced.returncode == 0, forced.stderr
    assert len((out / "journal.jsonl").read_text().splitlines()) == 1


def test_without_the_study_extra_a_study_says_so_and_runs_here_to_the_same_rows(tmp_path):
    """No dask, no pyarrow (an install without extras): one line names the extra as a wheel
    user installs it, the runs run in the process, and the rows are those of the cluster."""
    import no_extras

    spec = write(tmp_path, SMALL)
    plain = study(spec, "-o", tmp_path / "plain", "--no-figures", env=no_extras.env(dict(os.environ), tmp_path / "ne"))
    assert plain.returncode == 0, plain.stderr[-3000:]
    needs = [line for line in plain.stderr.splitlines() if "pip install 'dualarm[study]'" in line]
    assert len(needs) == 2 and "running the runs in this process" in needs[0], plain.stderr
    assert "no results.parquet" in needs[1] and "Traceback" not in plain.stderr
    assert not (tmp_path / "plain" / "results.parquet").exists()
    assert json.loads((tmp_path / "plain" / "summary.json").read_text())["runs"]["done"] == 8
    local = study(spec, "-o", tmp_path / "local", "--no-figures", "--workers", "1")
    assert local.returncode == 0, local.stderr[-3000:]

    def rows(d):
        return {r: {k: v for k, v in row.items() if k != "wall_time_s"} for r, row in Journal(d / "journal.jsonl").read().items()}

    assert rows(tmp_path / "plain") == rows(tmp_path / "local")


def test_one_run_alone_writes_its_metrics_and_figures(tmp_path):
    spec, out = write(tmp_path, SMALL), tmp_path / "run1"
    r = study(spec, "--run", 1, "-o", out)
    assert r.returncode == 0, r.stderr
    record = json.loads((out / "metrics.json").read_text())
    assert record["run"] == 1 and record["overrides"] == json.loads(json.dumps(load_spec(spec).overrides(1)))
    assert (out / "fig3_position_tracking.png").is_file()
    bad = study(spec, "--run", 8, "-o", out)
    assert bad.returncode == 2 and bad.stderr.strip() == \
        "study: run = 8 is out of range: allowed 0 to 7 (the study has 8 runs)"
    again = study(spec, "--run", 1, "-o", out)       # its files are never written over silently
    assert again.returncode == 2 and "holds 5 entries" in again.stderr and "--overwrite" in again.stderr
    assert study(spec, "--run", 1, "-o", out, "--overwrite").returncode == 0


def test_an_unreachable_scheduler_is_one_line_and_exit_2(tmp_path):
    port = _free_port()
    r = study(write(tmp_path, SMALL), "-o", tmp_path / "o", "--scheduler", f"tcp://127.0.0.1:{port}",
              "--connect-timeout", "1")
    assert r.returncode == 2
    assert len(r.stderr.splitlines()) == 1 and r.stderr.startswith(f"study: --scheduler tcp://127.0.0.1:{port}: ")


# ------------------------------------------------------------------------ a real cluster


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def processes(tmp_path):
    """Start processes in their own groups, stderr to ``<name>.log``; every one is killed at the end."""
    started = []

    def start(name, cmd, **kw):
        with (tmp_path / f"{name}.log").open("w") as log:
            p = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=log, **kw)
        started.append(p)
        return p

    yield start
    for p in started:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
        p.wait(timeout=30)


def _wait_for(what, predicate, timeout=180.0):
    """Poll ``predicate`` (no timing assumption: the bound is only against a hang)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"gave up waiting for {what}"
        time.sleep(0.05)


def _journal_rows(path: Path) -> int:
    return len(path.read_text().splitlines()) if path.is_file() else 0


def test_a_cluster_that_loses_a_worker_mid_study_still_returns_every_row(tmp_path, processes):
    """A TLS cluster (``dask scheduler --protocol tls`` and two workers with one CA's certificate)
    reached with ``--scheduler tls://... --tls-ca-file --tls-cert --tls-key``."""
    from distributed import Client
    from distributed.security import Security

    spec = write(tmp_path, "scenario: paper\nduration: 0.3\nsamples: 12\nseed: 5\nvary:\n"
                           "  controller.K_I: {grid: [0.5, 5.0]}\n  object.mass: {uniform: [1.5, 3.0]}\n")
    gate, sched_file = tmp_path / "gate", tmp_path / "scheduler.json"
    gate.mkdir()
    cert, key = write_pems(tmp_path, Security.temporary(), "cluster")  # self-signed: its own CA
    tls = ["--tls-ca-file", str(cert), "--tls-cert", str(cert), "--tls-key", str(key)]
    env = {**os.environ, "STUDY_GATE_DIR": str(gate), "PYTHONPATH": str(ROOT)}
    processes("scheduler", [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
               "--protocol", "tls", *tls, "--no-dashboard", "--scheduler-file", str(sched_file)], cwd=tmp_path, env=env)
    # the scheduler writes the file in place: wait until it holds the whole JSON, not only until it exists
    _wait_for("the scheduler's file", lambda: sched_file.is_file() and sched_file.read_text().rstrip().endswith("}"))
    address = json.loads(sched_file.read_text())["address"]
    assert address.startswith("tls://127.0.0.1:"), address
    workers = [processes(f"worker{i}", [sys.executable, "-m", "distributed.cli.dask_worker", address, *tls,
                                        "--nthreads", "1", "--no-nanny", "--no-dashboard", "--host", "127.0.0.1",
                                        "--local-directory", str(tmp_path / f"worker{i}"), "--preload", str(GATE)],
                         cwd=tmp_path, env=env) for i in range(2)]
    with Client(address, timeout="60s", security=Security(tls_ca_file=str(cert), tls_client_cert=str(cert),
                                                          tls_client_key=str(key), require_encryption=True)) as c:
        c.wait_for_workers(2, timeout=180)
    # another CA's certificate: the scheduler refuses the study at the handshake
    other, other_key = write_pems(tmp_path, Security.temporary(), "other")
    refused = study(spec, "--scheduler", address, "--tls-ca-file", other, "--tls-cert", other, "--tls-key", other_key,
                    "-o", tmp_path / "refused", "--connect-timeout", "2")
    assert refused.returncode == 2 and refused.stderr.startswith(f"study: --scheduler {address}: cannot connect "
                                                                 f"within 2 s (FatalCommClosedError: TLS certificate "
                                                                 f"does not match"), refused.stderr
    for i in range(2):  # two batches of two runs may go, then every task waits in a worker
        (gate / f"token-{i:03d}").touch()
    out = tmp_path / "cluster"
    run = processes("study", [sys.executable, "-m", "dualarm_sim.experiments.study", str(spec), "--scheduler", address, *tls,
                     "--batch", "2", "-o", str(out), "--no-figures"], cwd=ROOT)
    journal = out / "journal.jsonl"
    waiting = {gate / f"waiting-{w.pid}" for w in workers}
    _wait_for("the first rows, then both workers waiting in a task",
              lambda: _journal_rows(journal) == 4 and all(p.exists() for p in waiting))
    assert run.poll() is None and _journal_rows(journal) == 4, "runs remain while the worker is lost"
    os.killpg(workers[0].pid, signal.SIGKILL)
    workers[0].wait(timeout=30)
    for i in range(2, 40):  # enough for every batch left, including the lost worker's
        (gate / f"token-{i:03d}").touch()
    assert run.wait(timeout=240) == 0, (tmp_path / "study.log").read_text()[-3000:]
    assert _journal_rows(journal) == 24, "every row once"
    local = study(spec, "--workers", "1", "-o", tmp_path / "local", "--no-figures")
    assert local.returncode == 0, local.stderr
    assert rows_of(out / "results.parquet") == rows_of(tmp_path / "local" / "results.parquet")
