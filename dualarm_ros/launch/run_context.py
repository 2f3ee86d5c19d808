"""What was run, as ``summary.json`` records it: enough to run the same thing again.

The scenario (its name, its file and the file's SHA-256, whether it is bundled), every
``--set`` and the params file (with its SHA-256), the clock, the duration, the project's
version, the command line that reruns it (:func:`rerun_command`, paths absolute) and where
the outputs went.
"""

from __future__ import annotations

import shlex
from pathlib import Path


def project_version() -> str:
    """The installed distribution's version, else the package's ``__version__``, else "unknown"."""
    from importlib import metadata

    try:
        return metadata.version("dualarm")
    except metadata.PackageNotFoundError:
        import dualarm_ros

        return str(getattr(dualarm_ros, "__version__", "unknown"))


def _sha256(path: Path) -> str | None:
    import hashlib

    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def _is_path(arg) -> bool:
    p = Path(str(arg))
    return bool(p.suffix) or p.is_file()


def bundled_scenario_file(name: str) -> Path | None:
    """Where the bundled scenario ``name`` is, if it can be found."""
    from dualarm_sim.params import scenario as params

    finder = getattr(params, "scenario_file", None)
    if callable(finder):
        try:
            return Path(finder(name))
        except Exception:  # noqa: BLE001 - a finder we do not know: no file, the name still says it
            return None
    config = getattr(params, "CONFIG_DIR", None)
    if config is not None and (Path(config) / "scenarios" / f"{name}.yaml").is_file():
        return Path(config) / "scenarios" / f"{name}.yaml"
    return None


def scenario_source(arg, sc) -> dict:
    """The scenario's name, file (absolute) and the file's SHA-256, and whether it is bundled."""
    bundled = not _is_path(arg)
    path = bundled_scenario_file(str(arg)) if bundled else Path(str(arg)).resolve()
    return {"name": sc.name, "argument": str(arg), "bundled": bundled,
            "file": str(path) if path is not None else None,
            "sha256": _sha256(path) if path is not None else None}


def overrides(args) -> dict:
    """Every ``--set NAME=VALUE`` (as given) and the params file (absolute, with its SHA-256)."""
    pf = getattr(args, "params_file", None)
    path = Path(pf).resolve() if pf else None
    return {"set": list(getattr(args, "set", None) or []), "params_file": str(path) if path else None,
            "params_file_sha256": _sha256(path) if path else None}


#: run_all's options that change what a run does, as (attribute, option).
RERUN_OPTIONS = (("clock", "--clock"), ("duration", "--duration"), ("scenario", "--scenario"),
                 ("params_file", "--params-file"), ("set", "--set"), ("restart", "--restart"),
                 ("compose", "--compose"), ("rt", "--rt"), ("idle_poll", "--idle-poll"),
                 ("affinity", "--affinity"), ("discovery", "--discovery"), ("timing", "--timing"),
                 ("record", "--record"), ("output", "--output"))


def rerun_command(args) -> str:
    """The command line that runs the same thing again (paths absolute).

    >>> from types import SimpleNamespace
    >>> rerun_command(SimpleNamespace(clock="sim", duration=2.0, scenario="paper", set=["controller.K_I=0.5"],
    ...                               compose=True, rt=True, output=None))
    'python -m dualarm_ros.run_all --clock sim --duration 2 --scenario paper --set controller.K_I=0.5 --compose'
    """
    cmd = ["python", "-m", "dualarm_ros.run_all"]
    for attr, opt in RERUN_OPTIONS:
        v = getattr(args, attr, None)
        if v is None or v is False or v == []:
            if v is False and attr in ("compose", "rt"):
                cmd.append("--no-" + opt[2:])
            continue
        if v is True:
            if attr != "rt":  # on by default
                cmd.append(opt)
        elif isinstance(v, (list, tuple)):
            for item in v:
                cmd += [opt, str(item)]
        elif isinstance(v, float):
            cmd += [opt, f"{v:g}"]
        elif isinstance(v, Path) or (attr == "scenario" and _is_path(v)):
            cmd += [opt, str(Path(v).resolve())]
        else:
            cmd += [opt, str(v)]
    return shlex.join(cmd)


def run_context(args, sc) -> dict:
    """What was run: enough to run it again."""
    out_dir = getattr(args, "output", None)
    record = getattr(args, "record", None)
    return {"scenario": scenario_source(getattr(args, "scenario", sc.name), sc), "overrides": overrides(args),
            "clock": args.clock, "duration_s": args.duration, "version": project_version(),
            "command": rerun_command(args),
            "outputs": {"dir": str(Path(out_dir).resolve()) if out_dir else None,
                        "files": ["summary.json", "run.npz"] if out_dir else [],
                        "record": str(Path(record).resolve()) if record else None}}
