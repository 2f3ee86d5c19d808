"""Shared fixtures: the paper scenario and a three-arm variant."""

import pytest

from dualarm_sim.params.scenario import ArmParams, load_scenario


def three_arm(sc):
    """The paper scenario plus a third, different arm below the object, grasping its bottom."""
    third = ArmParams(base=(0.8, -1.0), link_lengths=(1.2, 1.0), link_masses=(0.8, 0.6),
                      elbow="up", grasp_offset=(0.0, -0.2))
    ref = sc.reference.replace(F_Id=(5.0, 5.0, -5.0, -5.0, 0.0, 0.0))
    return sc.replace(name="three_arms", arms=sc.arms + (third,), reference=ref)


@pytest.fixture
def paper():
    return load_scenario("paper")


@pytest.fixture(params=[2, 3], ids=["k2", "k3"])
def any_k(request):
    sc = load_scenario("paper")
    return sc if request.param == 2 else three_arm(sc)


# ---------------------------------------------------------------- ROS process tests
import fcntl
import itertools
import os
import random
import tempfile

# Each test that starts ROS processes gets its own ROS_DOMAIN_ID, so tests (and parallel
# CI jobs on one machine) never see each other; discovery stays on loopback. A domain is
# claimed with a lock file for as long as the test uses it: two pytest sessions on one
# machine once drew the same domain, and a plant followed the other session's controller.
_DOMAINS = itertools.count(random.Random(os.getpid()).randrange(1, 101))


def _claim_domain():
    """``(domain id, open lock file)``: the next ROS_DOMAIN_ID (1-101; above, ports can
    clash with ephemeral ones) that no other process holds the lock of."""
    for _ in range(101):
        domain = next(_DOMAINS) % 101 + 1
        lock = open(os.path.join(tempfile.gettempdir(), f"dualarm-ros-domain-{domain}.lock"), "w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        return domain, lock
    raise RuntimeError("ROS_DOMAIN_ID: all of 1-101 are held by other test sessions")


def _claim():
    """:func:`_claim_domain`, after the host's half-made Fast DDS ports are gone: the
    nodes of ours clear them too, but a client made in the test's own process would hang
    on one (dualarm_ros/runtime/shm_ports.py)."""
    from dualarm_ros.runtime.shm_ports import remove_half_made_ports

    remove_half_made_ports()
    return _claim_domain()


@pytest.fixture
def ros_env():
    """Environment for child processes: a ROS_DOMAIN_ID of its own and loopback-only discovery."""
    domain, lock = _claim()
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONUNBUFFERED"] = "1"
    with lock:
        yield env


@pytest.fixture(scope="module")
def ros_domain_module():
    """A ROS_DOMAIN_ID of its own for a module that runs nodes inside the pytest process
    (claimed as for ``ros_env``)."""
    domain, lock = _claim()
    with lock:
        yield domain


# ----------------------------------------------------------- property-based tests
# One Hypothesis profile for every property test: a bounded budget that fits a loaded
# 2-core CI machine, no timing failures, and in CI (CI set) the same examples on every run
# with no example database written.
from hypothesis import settings

settings.register_profile(
    "dualarm", deadline=None, max_examples=200, derandomize=bool(os.environ.get("CI")),
    **({"database": None} if os.environ.get("CI") else {}))
settings.load_profile("dualarm")


def pytest_collection_modifyitems(config, items):
    """Every test that starts ROS processes (the ``ros_env`` fixture) carries the ``ros``
    marker, marked by hand or not (``-m "not ros"``: the offline tests alone). ``make test``
    runs the ones marked ``wall`` (judged on a wall-clock graph's timing) one at a time,
    the other ``ros`` ones after them, and the rest beside both (tests/suite.py).

    The tests marked ``slow`` run first, then the other ``ros`` ones, then the rest, each in
    its collected order: the workers of pytest-xdist then end on short tests. In collected
    order the slowest ones (tests/test_perf_durations.py, 40-60 s each) came near the end,
    and one worker ran them for four minutes while the others had finished."""
    for item in items:
        if "ros_env" in getattr(item, "fixturenames", ()) and not item.get_closest_marker("ros"):
            item.add_marker(pytest.mark.ros)
    items.sort(key=lambda item: 0 if item.get_closest_marker("slow") else 1 if item.get_closest_marker("ros") else 2)
