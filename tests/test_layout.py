"""The house rules the layout promises: the library is free of ROS, the private rclpy API
has one home that checks its version, and no module grows past a readable size."""

import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
#: "No module over about 600 lines."
MAX_LINES = 650


def _modules(package: str) -> list[pathlib.Path]:
    return sorted((ROOT / package).rglob("*.py"))


def test_the_library_never_imports_rclpy():
    """Importing every dualarm_sim module loads no rclpy (nor any other ROS package)."""
    names = [".".join(p.relative_to(ROOT).with_suffix("").parts) for p in _modules("dualarm_sim")]
    code = ("import importlib, sys\n"
            f"for n in {names!r}:\n"
            "    importlib.import_module(n)\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rcl_interfaces', 'rosidl_runtime_py'))\n"
            "print(bad)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]", f"dualarm_sim imported ROS modules: {out.stdout.strip()}"


def test_only_runtime_rcl_touches_the_private_rclpy_api():
    private = re.compile(r"implementation_singleton|\.take_message\b|\bWaitSet\(")
    home = ROOT / "dualarm_ros" / "runtime" / "rcl.py"
    users = [str(p.relative_to(ROOT)) for p in _modules("dualarm_ros") + _modules("dualarm_sim")
             if p != home and private.search(p.read_text())]
    assert users == [], f"private rclpy API used outside dualarm_ros/runtime/rcl.py: {users}"
    assert private.search(home.read_text())


def test_the_rclpy_version_check_refuses_another_series():
    from dualarm_ros.runtime.rcl import RCLPY_SERIES, UnsupportedRclpy, check_version

    check_version(".".join(str(p) for p in RCLPY_SERIES) + ".9")
    for other in ("8.0.0", "7.2.1", "6.9.0", "rolling"):
        with pytest.raises(UnsupportedRclpy, match=rf"rclpy {re.escape(other)} is installed.*written for rclpy 7\.1\.x"):
            check_version(other)


@pytest.mark.parametrize("package", ["dualarm_sim", "dualarm_ros"])
def test_no_module_is_over_about_600_lines(package):
    long = {str(p.relative_to(ROOT)): n for p in _modules(package)
            if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert long == {}, f"split these by concern: {long}"


def test_no_module_is_named_for_common_things():
    vague = {"common", "utils", "util", "helpers", "misc"}
    found = [str(p.relative_to(ROOT)) for p in _modules("dualarm_ros") + _modules("dualarm_sim") if p.stem in vague]
    assert found == []
