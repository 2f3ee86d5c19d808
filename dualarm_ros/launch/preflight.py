"""run_all's checks before anything starts: every error one line for the user.

The scenario, the ``--params-file`` and every ``--set`` are checked against the one schema
(:mod:`dualarm_sim.params.scenario`: a misspelt name gets the nearest valid names), then the
engine is built once; ``--record DIR`` must be a new or empty, writable directory; the
Foxglove port must be free and every ``--foxglove-allow-origin`` an origin; the output
directory new or empty (or ``--overwrite``); and ``--cpu-limit`` enters its cgroup here,
before any child, so that they inherit it.
"""

from __future__ import annotations

import atexit
from pathlib import Path

from dualarm_sim.cli import OutputError, resolve_output
from dualarm_sim.errors import ParameterError
from dualarm_sim.model.engines import engine_error
from dualarm_sim.params.scenario import check_overrides, load_scenario, parameter_names, parse_override, suggest


def _flatten(data, prefix: str = "") -> dict:
    """A params file's nested ``ros__parameters`` as dotted names (``controller: {K_I: 1}``)."""
    out = {}
    for key, value in (data or {}).items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def params_file_values(path: Path) -> tuple[dict, list[str]]:
    """The parameters in a ROS 2 params file, by dotted name (every node section merged), and
    one line per problem with the file itself."""
    import yaml

    if not path.is_file():
        return {}, [f"--params-file {str(path)!r} does not exist: allowed a ROS 2 params file (YAML)"]
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except (yaml.YAMLError, UnicodeDecodeError, OSError) as err:
        return {}, [f"--params-file {str(path)!r} is not valid YAML: {' '.join(str(err).split())}"]
    hint = "allowed <node or /**>: {ros__parameters: {NAME: VALUE}}"
    if not isinstance(data, dict):
        return {}, [f"--params-file {str(path)!r} is not a mapping of node names: {hint}"]
    values, errors = {}, []
    for node, section in data.items():
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters", {}), dict) \
                or set(section) - {"ros__parameters"}:
            errors.append(f"--params-file {str(path)!r}: section {node!r} has no ros__parameters mapping: {hint}")
            continue
        values.update(_flatten(section.get("ros__parameters")))
    return values, errors


def check_config(args):
    """The scenario, the params file and every --set checked against the one schema, before
    anything starts: ``(scenario, [])`` or ``(None, one line per error)``."""
    from ..runtime.parameters import NODE_PARAMETER_PREFIXES, NODE_PARAMETERS

    try:
        sc = load_scenario(args.scenario)
    except ParameterError as err:
        return None, [str(err)]
    errors, given = [], [("--duration: ", {"sim.duration": float(args.duration)})]  # every node gets it
    if args.params_file:
        values, file_errors = params_file_values(args.params_file)
        errors += file_errors
        given += [(f"--params-file {args.params_file}: ", values)]
    sets = {}
    for item in args.set or []:
        try:
            name, value = parse_override(item)
        except ParameterError as err:
            errors.append(str(err))
            continue
        sets[name] = value
    given += [("--set ", sets)]
    schema = set(parameter_names(sc.k))
    known = schema | set(NODE_PARAMETERS)
    resolved = sc
    for where, values in given:
        for name in values:
            if name not in known and not name.startswith(NODE_PARAMETER_PREFIXES):
                errors.append(f"{where}{name} is not a parameter{suggest(name, known)}")
        resolved, errs = check_overrides(resolved, {n: v for n, v in values.items() if n in schema})
        errors += [where + e for e in errs]
    if not errors:  # the engine builds: MuJoCo installed, a user's MJCF loads with the names it needs
        errors = [e for e in [engine_error(resolved)] if e]
    return (None, errors) if errors else (sc, [])


def check_record_dir(path: Path) -> str | None:
    """Why a bag cannot be recorded at ``path`` (exists and not empty, not writable, no
    space), or None; the directory is created, so the recorder finds it new and empty."""
    from dualarm_sim.recordings.errors import BagError

    from ..bag.writer import preflight

    try:
        preflight(path)
    except BagError as err:
        return f"--record: {err}"
    return None


def check_before_start(args):
    """Everything checked before anything starts: ``(scenario, the entered CpuLimit or None,
    [])``, or ``(..., one line per error)``; nothing is started when there are errors."""
    sc, errors = check_config(args)
    if not errors and args.record:
        errors = [e for e in [check_record_dir(args.record)] if e]
    if not errors and args.foxglove is not None:
        from ..foxglove.access import check_origin
        from ..foxglove.bridge import check_listen

        errors = [f"--foxglove {args.foxglove}: {why}" for why in [check_listen(args.foxglove_host, args.foxglove)]
                  if why]
        for origin in args.foxglove_allow_origin:
            try:
                check_origin(origin)
            except ValueError as err:
                errors.append(str(err))
    if not errors:  # new or empty (or --overwrite), before anything starts
        try:
            resolve_output(args)
        except OutputError as err:
            errors = [str(err)]
    limit = None
    if not errors and args.cpu_limit is not None:
        from .cpulimit import CpuLimit, CpuLimitError

        try:
            limit = CpuLimit(args.cpu_limit)
            limit.enter()  # before any child: they inherit the group
            atexit.register(limit.leave)  # whatever ends run_all (leave is idempotent)
        except CpuLimitError as err:
            errors = [str(err)]
    return sc, limit, errors
