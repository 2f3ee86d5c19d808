"""What every command of the project shares on its command line.

- One output option, ``-o/--output DIR``, and one policy for it (:func:`output_dir`): a
  run never writes into a directory that holds files unless ``--overwrite`` is given.
  Without ``-o`` each run gets a new directory ``out/<command>/<date>_<time>``, and
  ``out/<command>/latest`` names the newest; a DIR given must be new or empty.
- One ``--duration S`` (:func:`add_duration`), checked by the schema's ``sim.duration``.
- ``--scenario NAME|PATH`` naming the bundled scenarios; ``--scenario`` alone lists them.
- Help that shows each option's default and ends with examples, in the console scripts a
  pip install has (``dualarm-sim``, ``dualarm-run``, ...); a usage error is one line.
- :func:`command`: a reader of stdout that goes away (``dualarm-sim | head``) costs the
  command nothing but its remaining output: it finishes its work and writes its files.

>>> ap = parser("dualarm-demo", "Show the shared options.", ["dualarm-demo -o out/x"])
>>> add_output(ap, "demo")
>>> args = ap.parse_args([])
>>> args.output is None, args.output_what
(True, 'demo')
>>> text = " ".join(ap.format_help().split())
>>> "Examples: dualarm-demo -o out/x" in text, "out/demo/latest" in text
(True, True)
"""

from __future__ import annotations

import argparse
import atexit
import functools
import io
import os
import sys
import time
from pathlib import Path

from dualarm_sim.errors import DualarmError

#: Where every command writes when ``--output`` is not given: ``out/<what>/<date>_<time>``.
OUTPUT_ROOT = Path("out")
#: The link in ``out/<what>/`` to the newest run's directory.
LATEST = "latest"


class OutputError(DualarmError):
    """An output directory that cannot be used; the message is one line for the user."""


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults shown after each option's help; the description and examples kept as written."""

    def _get_help_string(self, action):
        text = action.help or ""
        d = action.default
        if "%(default)" in text or "default:" in text or d is None or d is False or d == argparse.SUPPRESS or d == []:
            return text
        if action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE):
            return text + " (default: %(default)s)"
        return text


class _Parser(argparse.ArgumentParser):
    """A parser whose usage errors are one line (``prog: message``) and exit code 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see --help)\n")


def parser(prog: str, description: str, examples: list[str], **kwargs) -> argparse.ArgumentParser:
    """An ``ArgumentParser`` whose help shows defaults and ends with ``examples``."""
    epilog = "Examples:\n" + "\n".join(f"  {e}" for e in examples) if examples else None
    return _Parser(prog=prog, description=description, epilog=epilog, formatter_class=_Formatter, **kwargs)


# --------------------------------------------------------------------------- outputs


class _DeprecatedOut(argparse.Action):
    """``--out DIR``: the old name of ``--output``, kept so that old scripts run."""

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"{parser.prog}: --out is deprecated; use -o/--output", file=sys.stderr)
        setattr(namespace, self.dest, values)


def add_output(ap: argparse.ArgumentParser, what: str, help: str = "directory the outputs are written to",
               default_text: str | None = None) -> None:
    """``-o/--output DIR`` and ``--overwrite``; :func:`output_dir` applies them.

    ``default_text`` replaces the default's description, for a command whose directory is
    not one per run (a study's directory is its journal: running again resumes it).
    """
    default = default_text or (f"a new directory {OUTPUT_ROOT}/{what}/<date>_<time>, and "
                               f"{OUTPUT_ROOT}/{what}/{LATEST} names the newest")
    ap.add_argument("-o", "--output", type=Path, default=None, metavar="DIR",
                    help=f"{help} (default: {default}); a DIR given must be new or empty unless --overwrite")
    ap.add_argument("--out", dest="output", type=Path, action=_DeprecatedOut, help=argparse.SUPPRESS)
    ap.add_argument("--overwrite", action="store_true",
                    help="write into DIR although it holds files (files of the same names are replaced)")
    ap.set_defaults(output_what=what)


def claim(path, overwrite: bool = False) -> Path:
    """The directory ``path``, created, when a run may write into it: new, empty, or
    ``overwrite``. Raises :class:`OutputError` otherwise (one line naming it)."""
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise OutputError(f"--output {d}: is a file: allowed a directory, new or empty")
    if not overwrite and d.is_dir():
        try:
            held = sorted(p.name for p in d.iterdir())
        except OSError as err:
            raise OutputError(f"--output {d}: cannot be read ({err.strerror or err})") from None
        if held:
            shown = ", ".join(held[:3]) + (", ..." if len(held) > 3 else "")
            raise OutputError(f"--output {d}: holds {len(held)} entr{'y' if len(held) == 1 else 'ies'} ({shown}) "
                              "of an earlier run: allowed a new or empty directory, or --overwrite")
    new = not d.exists()
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"--output {d}: cannot be created ({err.strerror or err})") from None
    if new:
        atexit.register(_remove_if_empty, d)
    return d


def _remove_if_empty(d: Path, latest: Path | None = None, previous: str | None = None) -> None:
    """At exit: a directory this run created and left empty (it stopped before writing) is
    removed, and ``latest`` points where it pointed before."""
    try:
        d.rmdir()
    except OSError:
        return  # it holds the run's files (or is gone)
    if latest is not None and latest.is_symlink() and os.readlink(latest) == d.name:
        try:
            latest.unlink()
            if previous is not None:
                latest.symlink_to(previous)
        except OSError:
            pass


def new_run_dir(what: str, root: Path | None = None) -> Path:
    """A new directory ``<root>/<what>/<date>_<time>[_N]`` (root: :data:`OUTPUT_ROOT`),
    created, with ``<root>/<what>/latest`` pointed at it."""
    base = (OUTPUT_ROOT if root is None else Path(root)) / what
    try:
        base.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
        for n in range(1, 1000):
            d = base / (stamp if n == 1 else f"{stamp}_{n}")
            try:
                d.mkdir()
                break
            except FileExistsError:
                continue
        latest = base / LATEST
        previous = os.readlink(latest) if latest.is_symlink() else None
        tmp = base / f".{LATEST}.{os.getpid()}"
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(d.name)
        os.replace(tmp, latest)   # atomic: a reader sees the old link or the new one
    except OSError as err:
        raise OutputError(f"{base}: cannot create a run directory in it ({err.strerror or err})") from None
    atexit.register(_remove_if_empty, d, latest, previous)
    return d


def resolve_output(args) -> Path:
    """Apply the output policy to the parsed ``args`` (of :func:`add_output`): the
    directory this run writes to, created, also set as ``args.output``; raises
    :class:`OutputError` for a DIR that cannot be used."""
    args.output = new_run_dir(args.output_what) if args.output is None else claim(args.output, args.overwrite)
    return args.output


def output_dir(ap: argparse.ArgumentParser, args) -> Path:
    """:func:`resolve_output`, and a DIR that cannot be used ends the command with one line
    and exit code 2 (``ap.error``)."""
    try:
        return resolve_output(args)
    except OutputError as err:
        ap.error(str(err))


def wrote(what: str, path: Path) -> str:
    """The last line of a command that wrote outputs: ``<what>: outputs in <path>``."""
    return f"{what}: outputs in {Path(path).resolve()}"


# --------------------------------------------------------------------------- duration, scenario


def _duration_spec():
    from dualarm_sim.params.scenario import SimParams

    f = SimParams.__dataclass_fields__["duration"]
    return f.metadata["spec"], f.default


def duration(text: str) -> float:
    """argparse type of ``--duration``: seconds, in the schema's range of ``sim.duration``.

    >>> duration("1.5")
    1.5
    >>> duration("0")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: sim.duration = 0.0 is out of range: allowed (0, 3600] s
    """
    from dualarm_sim.errors import ParameterError
    from dualarm_sim.params.schema import check_value

    spec, default = _duration_spec()
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds: allowed {spec.range_text()} "
                                         f"{spec.units}") from None
    try:
        return check_value("sim.duration", value, spec, default)
    except ParameterError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def seconds_at_least(minimum: float, why: str):
    """argparse type of a tool's seconds (``--duration``, a measuring window) whose figures
    need at least ``minimum`` s: the schema's upper bound of ``sim.duration`` above, and a
    shorter value refused in one line that names it, the allowed range and ``why``.

    >>> at_least_1 = seconds_at_least(1.0, "a p99.9 of 1 ms ticks needs 1000 of them")
    >>> at_least_1("1.001")
    1.001
    >>> at_least_1("0.5")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: 0.5 s is out of range: allowed [1, 3600] s (a p99.9 of 1 ms ticks needs 1000 of them)
    """
    spec, _ = _duration_spec()
    allowed = f"[{minimum:g}, {spec.hi:g}] {spec.units}"

    def seconds(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds: allowed {allowed}") from None
        if not minimum <= value <= spec.hi:  # NaN is refused too
            raise argparse.ArgumentTypeError(f"{value} s is out of range: allowed {allowed} ({why})")
        return value

    return seconds


def add_duration(ap: argparse.ArgumentParser, default: float | None, help: str, minimum: float | None = None,
                 why: str = "") -> None:
    """``--duration S``, checked by :func:`duration` (a bad one: one line, exit code 2); with
    ``minimum``, by :func:`seconds_at_least` (a tool whose figures a shorter run cannot have)."""
    if minimum is None:
        ap.add_argument("--duration", type=duration, default=default, metavar="S", help=help)
    else:
        ap.add_argument("--duration", type=seconds_at_least(minimum, why), default=default, metavar="S",
                        help=f"{help}; at least {minimum:g} s: {why}".replace("%", "%%"))


class _Scenario(argparse.Action):
    """``--scenario NAME|PATH``; given alone, it lists the bundled scenarios and exits."""

    def __call__(self, parser, namespace, values, option_string=None):
        if values is None:  # the list is the command's output: stdout
            sys.stdout.write(scenario_list())
            parser.exit(0)
        setattr(namespace, self.dest, values)


def scenario_list() -> str:
    """The bundled scenarios, a line each: name and the first sentence of its description."""
    from dualarm_sim.params.scenario import bundled_scenarios, load_scenario

    lines = ["bundled scenarios (--scenario NAME; or a scenario YAML file, config/scenarios/ for the layout):"]
    for name in bundled_scenarios():
        try:
            text = " ".join((getattr(load_scenario(name), "description", "") or "").split())
        except DualarmError as err:
            text = f"(does not load: {err})"
        lines.append(f"  {name:24s} {text.split('. ')[0].rstrip('.')}")
    return "\n".join(lines) + "\n"


def add_scenario(ap: argparse.ArgumentParser, default: str = "paper", help: str | None = None) -> None:
    """``--scenario NAME|PATH``, its help naming the bundled scenarios; alone, it lists them."""
    from dualarm_sim.params.scenario import bundled_scenarios

    text = help or "a bundled scenario (" + ", ".join(bundled_scenarios()) + ") or a scenario YAML file"
    ap.add_argument("--scenario", nargs="?", default=default, action=_Scenario, metavar="NAME|PATH",
                    help=text + "; --scenario alone lists the bundled ones")


def add_overrides(ap: argparse.ArgumentParser, help: str = "override a parameter, e.g. controller.K_I=0.5") -> None:
    """``--set NAME=VALUE`` (repeatable); :func:`chosen_scenario` applies them."""
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help=f"{help} (repeatable)")


def scenario_parser(prog: str, description: str, examples: list[str], output: tuple[str, str],
                    duration: tuple[float | None, str]) -> argparse.ArgumentParser:
    """The parser of a command that runs a scenario: ``-o/--output`` (``output``: the command's
    name under ``out/`` and the option's help, :func:`add_output`), ``--scenario`` and
    ``--duration`` (``duration``: its default and help)."""
    ap = parser(prog, description, examples)
    add_output(ap, output[0], help=output[1])
    add_scenario(ap)
    add_duration(ap, *duration)
    return ap


def chosen_scenario(command: str, args, extra: dict | None = None):
    """The scenario of ``args.scenario`` with ``args.set`` (:func:`add_overrides`, when the
    command has it), then ``extra``, applied; or None, after printing each error as one line
    ``command: error`` on stderr (the command then exits with code 2)."""
    from dualarm_sim.params.scenario import check_overrides, load_scenario, parse_override

    try:
        sc = load_scenario(args.scenario)
        sets = dict(parse_override(s) for s in getattr(args, "set", ()))
        sc, errors = check_overrides(sc, {**sets, **(extra or {})})
    except (DualarmError, OSError) as err:
        errors = [err]
    for err in errors:
        print(f"{command}: {err}", file=sys.stderr)
    return None if errors else sc


# --------------------------------------------------------------------------- stdout


def silence_stdout(stream=None) -> None:
    """After the reader of stdout went away (``tool | head``): later writes go nowhere."""
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), (stream or sys.stdout).fileno())
    except (OSError, ValueError, io.UnsupportedOperation):
        pass


class _PipeSafe:
    """``sys.stdout`` for a command: a write to a reader that went away silences stdout
    (:func:`silence_stdout`) instead of raising; everything else is the stream's own."""

    def __init__(self, stream):
        self._stream = stream

    def _safely(self, call, *a):
        try:
            return call(*a)
        except BrokenPipeError:
            silence_stdout(self._stream)
            return None

    def write(self, text):
        self._safely(self._stream.write, text)
        return len(text)

    def flush(self):
        self._safely(self._stream.flush)

    def __getattr__(self, name):
        return getattr(self._stream, name)


def command(main):
    """Decorate a command's ``main``: its stdout survives a reader that goes away (the
    command still does all its work and returns its own exit code)."""

    @functools.wraps(main)
    def run(*args, **kwargs):
        before = sys.stdout
        if not isinstance(before, _PipeSafe) and before is not None:
            sys.stdout = _PipeSafe(before)
        try:
            return main(*args, **kwargs)
        finally:
            if sys.stdout is not before:
                sys.stdout.flush()
                sys.stdout = before

    return run
