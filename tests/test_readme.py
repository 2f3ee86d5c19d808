"""The README is the front door and docs/ the reference: what a reader is promised there.

The README stays short and has the sections a new user looks for; neither it nor a page
under docs/ reads as a diary (dates, issue numbers, sessions); every relative link leads to
a file that exists; and every command the README shows is one the code has, with the
options the README gives it. The README's ``>>>`` examples run as doctests
(``--doctest-glob='*.md'`` in pyproject.toml).
"""

import pathlib
import re
import shlex
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))

#: "At most about 15,000 characters."
MAX_README_CHARS = 15_500

#: The sections a user looks for, as level-2 headings of the README.
SECTIONS = [
    "What this is",
    "Two commands",
    "Reading the output of `make run`",
    "Changing the scenario and the gains",
    "Live tuning",
    "Recording and analysis",
    "The library from Python",
    "Architecture",
    "Documentation",
]

MONTHS = ("January|February|March|April|May|June|July|August|September|October|November|December|"
          "Jan|Feb|Mar|Apr|Jun|Jul|Aug|Sep|Sept|Oct|Nov|Dec")
DIARY = [
    (re.compile(r"\b20\d\d-\d\d-\d\d\b"), "a date"),
    (re.compile(rf"\b({MONTHS})\.?\s+(\d{{1,2}},?\s+)?20\d\d\b", re.IGNORECASE), "a month and year"),
    (re.compile(r"\bissue\s*#?\s*\d+|\bissue\s*#", re.IGNORECASE), "an issue number"),
    (re.compile(r"\bsessions?\b", re.IGNORECASE), "a session"),
    (re.compile(r"\btoday\b|\byesterday\b", re.IGNORECASE), "'today'"),
    (re.compile(r"\b(before|after) this change\b|\bthis (change|commit|PR)\b", re.IGNORECASE),
     "a change's history"),
]

#: [text](target) and ![alt](target); the target up to a space or ')'.
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def _pages():
    return [README] + DOCS


def _without_code(text: str) -> str:
    """The text outside fenced code blocks (a link in a shell example is not a link)."""
    return re.sub(r"^```.*?^```", "", text, flags=re.MULTILINE | re.DOTALL)


def test_readme_is_short():
    n = len(README.read_text(encoding="utf-8"))
    assert n <= MAX_README_CHARS, f"README.md has {n} characters: allowed at most {MAX_README_CHARS}"


def test_readme_has_the_sections_a_user_looks_for():
    headings = re.findall(r"^## (.+?)\s*$", README.read_text(encoding="utf-8"), flags=re.MULTILINE)
    missing = [s for s in SECTIONS if s not in headings]
    assert missing == [], f"README.md lacks the sections {missing}; it has {headings}"


def test_readme_has_one_figure_that_exists():
    images = re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", README.read_text(encoding="utf-8"))
    assert images, "README.md shows no figure"
    assert all((ROOT / im).is_file() for im in images), images


@pytest.mark.parametrize("page", _pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_reference_not_diary(page):
    """No dates, issue numbers, sessions or 'today': the pages describe the code as it is."""
    text = page.read_text(encoding="utf-8")
    hits = []
    for i, line in enumerate(text.splitlines(), 1):
        for pattern, what in DIARY:
            m = pattern.search(line)
            if m:
                hits.append(f"{page.relative_to(ROOT)}:{i}: {what}: {m.group(0)!r}")
    assert hits == [], "\n".join(hits)


@pytest.mark.parametrize("page", _pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_point_to_files_that_exist(page):
    broken = []
    for target in LINK.findall(_without_code(page.read_text(encoding="utf-8"))):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue  # http:, https:, mailto: and anchors in the same page
        path = (page.parent / target.split("#", 1)[0]).resolve()
        if not path.exists():
            broken.append(target)
    assert broken == [], f"{page.relative_to(ROOT)} links to missing files: {broken}"


def _readme_commands() -> list[list[str]]:
    """Each ``python -m MODULE ...`` line of the README's shell blocks, as arguments."""
    blocks = re.findall(r"^```sh\n(.*?)^```", README.read_text(encoding="utf-8"), flags=re.MULTILINE | re.DOTALL)
    commands = []
    for line in "\n".join(blocks).splitlines():
        line = line.split(" #", 1)[0].split(">", 1)[0].strip()
        if line.startswith("python -m "):
            commands.append(shlex.split(line)[2:])
    return commands


def _long_options(args: list[str]) -> list[str]:
    return [a.split("=", 1)[0] for a in args if a.startswith("-")]


def test_the_readme_shows_commands():
    """The parser below finds the commands (so the check after it has something to check)."""
    modules = {c[0] for c in _readme_commands()}
    assert {"dualarm_ros.run_all", "dualarm_ros.record", "dualarm_ros.analyze",
            "dualarm_ros.param", "dualarm_sim.reproduce"} <= modules, modules


#: Verbs of the commands that have them (``topic echo``, ``param set``): their options are
#: in ``MODULE VERB --help``.
VERBS = {"list", "get", "set", "describe", "dump", "echo", "hz"}


@pytest.mark.parametrize("module", sorted({c[0] for c in _readme_commands()}))
def test_every_readme_command_exists_with_its_options(module):
    """``python -m MODULE [VERB] --help`` works and names every option the README gives it."""
    wanted: dict[tuple, set] = {}
    for c in _readme_commands():
        if c[0] == module:
            head = (module, c[1]) if len(c) > 1 and c[1] in VERBS else (module,)
            wanted.setdefault(head, set()).update(_long_options(c[len(head):]))
    for head, options in sorted(wanted.items()):
        argv = [sys.executable, "-m", *head, "--help"]
        out = subprocess.run(argv, capture_output=True, text=True, timeout=120, cwd=ROOT)
        assert out.returncode == 0, f"{' '.join(argv[2:])} exits {out.returncode}: {out.stderr[-1500:]}"
        missing = sorted(o for o in options if not re.search(rf"(^|[\s,\[]){re.escape(o)}\b", out.stdout))
        assert missing == [], f"README.md gives `{' '.join(head)}` options its --help lacks: {missing}"
