"""An environment in which none of the optional extras can be imported.

``env(base, tmp)`` writes a ``sitecustomize.py`` into ``tmp`` that puts ``None`` into
``sys.modules`` for each extra's top-level modules (so ``import numba`` raises
ModuleNotFoundError and ``importlib.util.find_spec("numba")`` is None, as in an install
without the extra) and returns ``base`` with ``tmp`` first on ``PYTHONPATH``; every
Python started from it, the children a command starts too, sees the same.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The import names of each extra's distributions (pyproject.toml's optional-dependencies).
IMPORT_NAMES = {"dask[distributed]": ("dask", "distributed"), "pyarrow": ("pyarrow",), "numba": ("numba",),
                "mujoco": ("mujoco",), "pytest": (), "rosbags": ("rosbags",), "mcap-ros2-support": ("mcap_ros2",),
                "hypothesis": ("hypothesis",), "websockets": ("websockets",),
                "cryptography": ("cryptography",), "pytest-xdist": (), "pytest-timeout": ()}


def blocked() -> list[str]:
    """The modules of every extra; a distribution without an entry above is an error."""
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    names = []
    for deps in extras.values():
        for dep in deps:
            dist = dep.split(">")[0].split("=")[0].split("<")[0].strip()
            if dist not in IMPORT_NAMES:
                raise KeyError(f"tests/no_extras.py: add the import names of the extra's {dist!r}")
            names += IMPORT_NAMES[dist]
    return sorted(set(names))


def env(base: dict, tmp: Path) -> dict:
    tmp.mkdir(parents=True, exist_ok=True)
    (tmp / "sitecustomize.py").write_text(
        "import sys\n" + "".join(f"sys.modules[{n!r}] = None\n" for n in blocked()))
    out = dict(base)
    out["PYTHONPATH"] = str(tmp) + (":" + base["PYTHONPATH"] if base.get("PYTHONPATH") else "")
    return out
