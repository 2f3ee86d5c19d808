"""The packages' public APIs: each ``__init__`` names its API in one ``public_api`` call; a name
is imported on first use, ``__all__`` and ``dir()`` list every name, and importing a package
loads none of its modules."""

import importlib
import json
import pathlib
import subprocess
import sys

import pytest

from dualarm_sim.exports import public_api

ROOT = pathlib.Path(__file__).resolve().parent.parent
PACKAGES = sorted(".".join(p.relative_to(ROOT).parent.parts) for p in (ROOT / "dualarm_sim").rglob("__init__.py")
                  if "public_api(globals()" in p.read_text())


def test_every_layer_states_its_api_with_public_api():
    assert {"dualarm_sim", "dualarm_sim.params", "dualarm_sim.model", "dualarm_sim.control", "dualarm_sim.reference",
            "dualarm_sim.simulation", "dualarm_sim.analysis", "dualarm_sim.drawing",
            "dualarm_sim.experiments"} <= set(PACKAGES)


@pytest.mark.parametrize("package", PACKAGES)
def test_importing_a_package_loads_none_of_its_modules(package):
    code = (f"import sys, {package} as p\n"
            "print(__import__('json').dumps([sorted(m for m in sys.modules if m.startswith('dualarm_sim')), p.__all__]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    loaded, names = json.loads(out.stdout)
    assert set(loaded) <= {"dualarm_sim", "dualarm_sim.exports", package}, loaded
    assert names and names == sorted(names)


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_resolves_and_is_listed(package):
    p = importlib.import_module(package)
    for name in p.__all__:
        value = getattr(p, name)
        assert value is vars(p)[name]            # kept once imported
        home = getattr(value, "__module__", None) or package
        assert home.startswith("dualarm_sim"), (name, home)
    assert set(p.__all__) <= set(dir(p))
    with pytest.raises(AttributeError, match=rf"module '{package}' has no attribute 'no_such_name'"):
        p.no_such_name


def test_a_public_name_imports_in_one_line():
    from dualarm_sim import DualarmError, load_scenario, simulate
    from dualarm_sim.errors import DualarmError as home
    from dualarm_sim.model import MultiArmSystem, PlanarArm
    from dualarm_sim.model.arm import PlanarArm as arm

    assert DualarmError is home and PlanarArm is arm and MultiArmSystem.__name__ == "MultiArmSystem"
    assert callable(load_scenario) and callable(simulate)


def test_public_api_refuses_a_name_given_twice_and_a_bare_string():
    space = {"__name__": "pkg"}
    with pytest.raises(ValueError, match=r"pkg: 'f' is given by both 'a' and 'b'"):
        public_api(space, {"a": ("f",), "b": ("g", "f")})
    with pytest.raises(TypeError, match=r"pkg: the names of 'a' are a tuple, not the string 'f'"):
        public_api(space, {"a": "f"})
    public_api(space, {"a": ("f", "g"), "b": ("e",)})
    assert space["__all__"] == ["e", "f", "g"] and space["__dir__"]() == sorted({*space, "e", "f", "g"})
