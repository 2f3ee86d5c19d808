"""The bundled configuration: the top-level ``config/`` (``scenarios/``, ``ros/``, ``studies/``),
installed as the package ``dualarm_config``, and its files found by name."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from dualarm_sim.errors import ParameterError


def config_dir() -> Path:
    """The directory of the bundled configuration: ``scenarios/`` and ``ros/``.

    The top-level ``config/`` of the source tree is installed as the package
    ``dualarm_config`` (``pyproject.toml`` maps it), so :mod:`importlib.resources` finds
    it in every install: a wheel or ``pip install .`` (in site-packages, beside ``dualarm_sim``), an
    editable install (the source tree's ``config/`` itself). Only a source tree that is on ``sys.path``
    without being installed has no ``dualarm_config``; its ``config/`` is then the one beside this package. The files are read and handed
    to ROS nodes as paths, so the package must be installed unzipped (pip always does).
    """
    try:
        root = resources.files("dualarm_config")
    except ModuleNotFoundError:  # a source tree on sys.path, not installed
        return Path(__file__).resolve().parents[2] / "config"
    if not isinstance(root, Path):
        raise ParameterError(f"the bundled configuration dualarm_config = {root} is not a directory: "
                             f"allowed an unzipped install (pip install .)")
    return root


#: The bundled configuration (:func:`config_dir`), found once at import.
CONFIG_DIR = config_dir()


def bundled_names(kind: str) -> list[str]:
    """The names of the YAML files in ``CONFIG_DIR/<kind>``, sorted."""
    return sorted(q.stem for q in (CONFIG_DIR / kind).glob("*.yaml"))


def bundled_scenarios() -> list[str]:
    """The names of the scenarios shipped with the project (``load_scenario(name)``)."""
    return bundled_names("scenarios")


def find_file(kind: str, what: str, path_or_name: str | Path) -> Path:
    """A bare name (no suffix) is ``CONFIG_DIR/<kind>/<name>.yaml``; anything else a path."""
    p = Path(path_or_name)
    if not p.suffix:
        p = CONFIG_DIR / kind / f"{path_or_name}.yaml"
    if not p.is_file():
        raise ParameterError(f"{what} {str(path_or_name)!r} not found (looked for {p}); "
                             f"allowed a file or a bundled name: {', '.join(bundled_names(kind))}")
    return p


def ros_params_file(path_or_name: str | Path) -> Path:
    """The ROS 2 params file to pass to ``--params-file``: a path, or a bundled name.

    The bundled files (``config/ros/<scenario>.yaml``) are generated from the scenarios
    of the same name by ``python -m dualarm_ros.docgen`` and hold every parameter.

    >>> ros_params_file("paper").relative_to(CONFIG_DIR).as_posix()
    'ros/paper.yaml'
    """
    return find_file("ros", "ROS params file", path_or_name)
