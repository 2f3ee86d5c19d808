"""What every command of the project shares on its command line.

One output option (``--output DIR``, short ``-o``, with a default under ``out/`` that the
command prints when it is done), help that shows each option's default, a ``--scenario``
option that names the bundled scenarios, and two or three examples at the end of every
``--help``. The library's commands (``dualarm_sim.reproduce``, ``dualarm_sim.bench``) and
the graph's (``dualarm_ros.run_all``, ``analyze``, ``record``, ``param``, ``topic``,
``bench``) all build their parsers here, so they read the same way.

>>> ap = parser("dualarm-demo", "Show the shared options.", ["dualarm-demo -o out/x"])
>>> add_output(ap, "demo")
>>> ap.parse_args([]).output
PosixPath('out/demo')
>>> text = " ".join(ap.format_help().split())
>>> "Examples: dualarm-demo -o out/x" in text, "(default: out/demo)" in text
(True, True)
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

#: Where every command writes when ``--output`` is not given: ``out/<what>``.
OUTPUT_ROOT = Path("out")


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


def parser(prog: str, description: str, examples: list[str], **kwargs) -> argparse.ArgumentParser:
    """An ``ArgumentParser`` whose help shows defaults and ends with ``examples``."""
    epilog = "Examples:\n" + "\n".join(f"  {e}" for e in examples) if examples else None
    return argparse.ArgumentParser(prog=prog, description=description, epilog=epilog,
                                   formatter_class=_Formatter, **kwargs)


def add_output(ap: argparse.ArgumentParser, what: str, help: str = "directory the outputs are written to") -> None:
    """``--output/-o DIR``, default ``out/<what>``; the command prints where it wrote."""
    ap.add_argument("-o", "--output", type=Path, default=OUTPUT_ROOT / what, metavar="DIR", help=help)


def add_scenario(ap: argparse.ArgumentParser) -> None:
    """``--scenario NAME|PATH``, its help naming the bundled scenarios."""
    from .params import bundled_scenarios

    ap.add_argument("--scenario", default="paper", metavar="NAME|PATH",
                    help="a bundled scenario (" + ", ".join(bundled_scenarios()) + ") or a scenario YAML file")


def wrote(what: str, path: Path) -> str:
    """The last line of a command that wrote outputs: ``<what>: outputs in <path>``."""
    return f"{what}: outputs in {Path(path).resolve()}"


def add_verbs(ap: argparse.ArgumentParser, verbs: dict) -> None:
    """One sub-command per verb module of a tool (``topic``, ``param``, ``bag``): each module
    has ``HELP``, ``EXAMPLES`` and ``add_arguments(parser)``; its help ends with its examples."""
    sub = ap.add_subparsers(dest="verb", required=True, metavar="{" + ",".join(verbs) + "}")
    for name, verb in verbs.items():
        verb.add_arguments(sub.add_parser(name, help=verb.HELP, description=verb.HELP,
                                          formatter_class=ap.formatter_class,
                                          epilog="Examples:\n" + "\n".join(f"  {e}" for e in verb.EXAMPLES)))


def silence_stdout() -> None:
    """After the reader of stdout went away (``tool | head``): later writes, at exit, go nowhere."""
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except OSError:
        pass


def run_verb(ap: argparse.ArgumentParser, verbs: dict, argv, error, code) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``; from ``--ros-args`` on kept for rclpy in
    ``args.ros_args``) and run the chosen verb's ``main(args)``, returning its exit code.

    An exception of type ``error`` is one line on stderr, ``<verb>: <message>``, and the exit
    code ``code(err)``; a reader of stdout that went away (``tool | head``) ends the command
    quietly with 0."""
    argv = list(sys.argv[1:] if argv is None else argv)
    split = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    args = ap.parse_args(argv[:split])
    args.ros_args = argv[split:]
    try:
        return verbs[args.verb].main(args)
    except error as err:
        print(f"{args.verb}: {err}", file=sys.stderr)
        return code(err)
    except BrokenPipeError:
        silence_stdout()
        return 0
