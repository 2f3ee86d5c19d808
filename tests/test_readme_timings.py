"""Every timing the README gives says what it was measured on (a busy machine takes four
times as long as an idle one), and none counts numba's compilation as a run's wall time
(tests/test_simulate.py holds the latter)."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"
#: A duration in prose: "6 s", "a minute", "40 minutes" (not t = 1 s, a period or a rate).
TIMING = re.compile(r"(?<![=\w.])(\d+(?:\.\d+)?\s?(?:s|min|minutes?)|a minute|an hour)\b(?![/^])")


def prose_lines():
    fenced = False
    for n, line in enumerate(README.read_text().splitlines(), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        yield n, line, fenced


def test_every_wall_time_in_the_readme_names_the_machine_it_was_measured_on():
    """A claim of how long a command takes: "(6 s ...)", "takes 6 s", "...: a minute" (not a
    run's length, "30 s of wall-clock time", nor program output)."""
    loose = []
    for n, line, fenced in prose_lines():
        for m in TIMING.finditer(line):
            before, after = line[:m.start()], line[m.end():]
            if after.lstrip().startswith("of ") or (fenced and "#" not in before):
                continue
            if not re.search(r"(\(|: |takes |took )$", before):
                continue
            if not re.match(r"[^.;)]*\bon (an? )?(idle |busy |shared )?(\d-core|\d cores)", after):
                loose.append(f"README.md:{n}: {line.strip()}")
    assert not loose, "\n".join(loose)
