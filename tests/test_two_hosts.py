"""Two hosts: the plant in one network namespace, controller and reference in another,
joined by a veth pair, DDS discovery on SUBNET over that private link only.

Each namespace holds only ``lo`` and its end of the veth pair (10.231.x.0/30), so SUBNET
discovery there can reach nothing but the peer namespace: the machine's real interfaces
are never used. Fast DDS is limited to UDPv4 (``FASTDDS_BUILTIN_TRANSPORTS``), as between two
real hosts, which share no memory (measured: with the default transports it did not use
shared memory across the namespaces either; the cut engaged the watchdog the same way).

The test skips, saying why, when network namespaces cannot be made (no ``ip``, not root,
no CAP_NET_ADMIN); under CI (``CI`` set, run as root) only a machine without ``ip`` skips,
and a failure to make them fails. The observer is the tests' own (``tests/graph_probe.py``, read through
``graph_wait.Observer``), run inside the plant's namespace.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from graph_wait import Observer

from dualarm_ros.runtime.process import die_with_parent

pytestmark = pytest.mark.ros
PY = sys.executable
HERE = Path(__file__).resolve()
ROOT = HERE.parent.parent


def _ip(*args, check=True):
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check, timeout=10)


class Hosts:
    """Two namespaces ``a`` (the plant's host) and ``b`` (the controller's) on one veth link."""

    def __init__(self, tag: str, subnet: int):
        self.a, self.b = f"da-{tag}-a", f"da-{tag}-b"
        self.veth_a, self.veth_b = f"da{tag}a"[:15], f"da{tag}b"[:15]
        self.ip_a, self.ip_b = f"10.231.{subnet}.1", f"10.231.{subnet}.2"
        self.procs: list[subprocess.Popen] = []
        self.made: list[str] = []

    def make(self) -> None:
        for ns in (self.a, self.b):
            _ip("netns", "add", ns)
            self.made.append(ns)
        _ip("link", "add", self.veth_a, "netns", self.a, "type", "veth", "peer", "name", self.veth_b,
            "netns", self.b)
        for ns, dev, addr in ((self.a, self.veth_a, self.ip_a), (self.b, self.veth_b, self.ip_b)):
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "addr", "add", f"{addr}/30", "dev", dev)
            # Discovery (SPDP) multicasts to 239.255.0.1. A real host routes that through its
            # default route; these namespaces have none, so give multicast a route over the
            # link (measured: without it 4 of 9 runs never discovered the other host, with it
            # every run did; a lone pair of participants managed without it, cause not isolated).
            _ip("-n", ns, "link", "set", dev, "multicast", "on", "up")
            _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)

    def interfaces(self, ns: str) -> list[str]:
        return [line.split()[0].split("@")[0] for line in _ip("-n", ns, "-br", "link").stdout.splitlines()]

    def set_link(self, up: bool) -> None:
        """Cut or restore the link at the plant's end (the peer sees carrier loss)."""
        _ip("-n", self.a, "link", "set", self.veth_a, "up" if up else "down")  # the address stays
        if up:  # the kernel drops the multicast route with the link
            _ip("-n", self.a, "route", "replace", "224.0.0.0/4", "dev", self.veth_a)

    def run(self, ns: str, args: list[str], env: dict, log: Path, **kw) -> subprocess.Popen:
        cmd = ["ip", "netns", "exec", ns, PY, *args]  # ip netns exec execs: the pid is Python's
        p = subprocess.Popen(cmd, env=env, cwd=ROOT, stderr=log.open("w"), preexec_fn=die_with_parent, **kw)
        self.procs.append(p)
        return p

    def stop(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in self.procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def remove(self) -> None:
        for ns in self.made:
            _ip("netns", "del", ns, check=False)  # deletes its veth end, and with it the pair


@pytest.fixture
def hosts(ros_env):
    if shutil.which("ip") is None:
        pytest.skip("two-host test needs iproute2's `ip` (not installed)")
    tag = str(os.getpid() % 100000)
    h = Hosts(tag, subnet=int(ros_env["ROS_DOMAIN_ID"]) % 250 + 1)
    try:
        try:
            h.make()
        except subprocess.CalledProcessError as err:
            why = (f"cannot make network namespaces here (`{' '.join(err.cmd)}`: "
                   f"{(err.stderr or '').strip() or err}); needs root (CAP_SYS_ADMIN and CAP_NET_ADMIN)")
            if os.environ.get("CI"):  # CI runs as root: a failure to make them is breakage
                pytest.fail(f"{why}; CI must run as root")
            pytest.skip(why)
        yield h
    finally:
        h.stop()
        h.remove()


def _ns_env(ros_env: dict) -> dict:
    """SUBNET discovery, for processes inside the private namespaces only, UDP only."""
    env = dict(ros_env)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _accepted(s) -> int:
    return int(s["values"]["commands_accepted"])


@pytest.mark.wall
def test_plant_and_controller_on_two_hosts(hosts, ros_env, tmp_path):
    """The loop closes over the veth link; cutting it engages the watchdog; restoring it resumes control."""
    # Only lo and the veth end in each namespace: SUBNET discovery cannot leave the link.
    for ns in (hosts.a, hosts.b):
        assert sorted(hosts.interfaces(ns)) == sorted(["lo", hosts.veth_a if ns == hosts.a else hosts.veth_b])
    env = _ns_env(ros_env)
    epoch_ns = time.time_ns() + 8_000_000_000  # all three share plant time 0 on the wall clock
    common = ["--ros-args", "-p", "scenario:=paper", "-p", "sim.duration:=300.0", "-p", f"epoch_ns:={epoch_ns}"]
    hosts.run(hosts.a, ["-m", "dualarm_ros.nodes.plant", *common], env, tmp_path / "plant.log")
    for node in ("controller", "reference"):
        hosts.run(hosts.b, ["-m", f"dualarm_ros.nodes.{node}", *common], env, tmp_path / f"{node}.log")
    st = Observer(env, "--max-seconds", "600", command_prefix=("ip", "netns", "exec", hosts.a), cwd=ROOT,
                  log=(tmp_path / "probe.log").open("w"))
    hosts.procs.append(st.proc)  # stopped with the nodes

    def logs() -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text()[-1500:]}" for p in sorted(tmp_path.glob("*.log")))

    # Timeouts are generous: on a shared 2-core machine the nodes can starve for seconds.
    try:
        # 1. The loop runs across the link: commands accepted, mode "command".
        first = st.wait("dualarm/plant", lambda s: s["values"]["mode"] == "command" and _accepted(s) > 500,
                        "plant accepting commands from the other host")
        run = st.wait("dualarm/plant",
                      lambda s: s["values"]["mode"] == "command" and _accepted(s) > _accepted(first),
                      "commands keep coming", 30, since=first["t"] + 0.01)
        v = run["values"]
        print(f"\ntwo hosts (veth, UDPv4): state->command latency at the plant p50 {v['latency_ms_p50']} ms, "
              f"p99 {v['latency_ms_p99']} ms, max {v['latency_ms_max']} ms; commands accepted "
              f"{v['commands_accepted']}, watchdog engagements so far {v['watchdog_engagements']}")
        ctrl = st.since("dualarm/controller", 0)
        if ctrl:
            c = ctrl[-1]["values"]
            print(f"controller over the link: rate {c.get('rate_hz')} Hz, period error p99 "
                  f"{c.get('period_error_ms_p99')} ms, state arrival p50 {c.get('state_arrival_ms_p50')} ms")
        engaged_before = int(v["watchdog_engagements"])

        # 2. Cut the link: the plant gets no command, the watchdog engages the safe hold.
        t_cut = time.monotonic()
        hosts.set_link(False)
        hold = st.wait("dualarm/plant", lambda s: s["values"]["mode"] == "hold"
                       and int(s["values"]["watchdog_engagements"]) > engaged_before,
                       "safe hold after the cut", 30, since=t_cut + 0.05)
        still = st.wait("dualarm/plant", lambda s: s["values"]["mode"] == "hold",
                        "still holding a second later", 30, since=hold["t"] + 0.5)
        assert _accepted(still) == _accepted(hold), "commands accepted while the link was down"
        print(f"link cut: safe hold, watchdog engagements {hold['values']['watchdog_engagements']}, "
              f"reported {hold['t'] - t_cut:.1f} s after the cut (diagnostics come at 1 Hz)")

        # 3. Restore it: commands return and the plant leaves the hold.
        t_up = time.monotonic()
        hosts.set_link(True)
        back = st.wait("dualarm/plant", lambda s: s["values"]["mode"] == "command"
                       and _accepted(s) > _accepted(still) + 200, "control resumed after the link came back",
                       since=t_up)
        print(f"link restored: mode command again after {back['t'] - t_up:.1f} s, commands accepted "
              f"{still['values']['commands_accepted']} -> {back['values']['commands_accepted']}, latency p50 "
              f"{back['values']['latency_ms_p50']} ms")
    except AssertionError as err:
        # The nodes' logs first and the observer's account last: a truncated report keeps the end.
        raise AssertionError(f"{logs()}\n{err}") from None
    for p in hosts.procs:
        assert p.poll() is None, f"a node exited early ({p.args[4:7]}, code {p.returncode})\n{logs()}"
