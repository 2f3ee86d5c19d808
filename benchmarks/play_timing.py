"""How late ``bag play`` sends: ``python -m benchmarks.play_timing [--bag BAG] [--runs 3]``.

Plays a sim-clock bag (1 kHz topics: about 8,000 messages a second; recorded first with
``run_all --clock sim --duration S --record``, ``--duration`` 10 s by default, unless
``--bag`` names one) at rate 1,
``--runs`` times, and prints per run the player's own measure of each message's send
time minus its due time (p50, p99, max: the last line of ``bag play``), then the worst
run. ``--subscriber`` plays each run into ``python -m dualarm_ros.record`` (a reliable,
keep-all subscriber of every topic, as a real consumer would be), which costs the
machine more. The target: p99 within 1 ms at rate 1.

A benchmark, not a test: the figures depend on the machine and on what else runs
(the load average is printed with each run). Every run uses its own ROS_DOMAIN_ID and
loopback-only discovery.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from dualarm_sim.cli import add_duration, add_output, command, output_dir, parser, wrote

PY = sys.executable
#: The last line of ``bag play``.
SUMMARY = re.compile(r"^play: (\d+) messages in ([0-9.]+) s.*sent p50 ([0-9.]+) ms, p99 ([0-9.]+) ms, "
                     r"max ([0-9.]+) ms[^;]*(?:; the bag reader was behind (\d+) times)?")


def _env(domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    env.pop("ROS_STATIC_PEERS", None)
    return env


#: The shortest bag recorded to play (simulated s), and why.
MIN_DURATION_S = 1.0
MIN_DURATION_WHY = "send - due p99 over at least 1000 messages of each 1 kHz stream"


def record_bag(out: Path, domain: int, duration: float = 10.0) -> Path:
    """A ``duration`` s sim-clock recording of the paper scenario in ``out/bag``."""
    bag = out / "bag"
    print(f"play_timing: recording a {duration:g} s sim-clock bag into {bag} (run_all) ...", flush=True)
    run = subprocess.run([PY, "-m", "dualarm_ros.run_all", "--clock", "sim", "--duration", f"{duration:g}",
                          "--record", str(bag), "--output", str(out / "run_all")],
                         env=_env(domain), capture_output=True, text=True)
    if run.returncode != 0:
        sys.exit(f"play_timing: run_all failed ({run.returncode}):\n{run.stdout[-2000:]}{run.stderr[-2000:]}")
    return bag


def play_once(bag: Path, domain: int, subscriber: bool, scratch: Path) -> dict:
    """One ``bag play`` at rate 1 (into a recorder with ``subscriber``); its timing figures."""
    env = _env(domain)
    rec = None
    if subscriber:
        rec = subprocess.Popen([PY, "-m", "dualarm_ros.record", str(scratch / f"replay{domain}")], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait = ["--wait-for-subscribers", "120"] if subscriber else []
        out = subprocess.run([PY, "-m", "dualarm_ros.bag.play", str(bag), "--progress-rate", "0", *wait],
                             env=env, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    finally:
        if rec is not None:
            rec.send_signal(signal.SIGINT)
            rec.wait(60)
    line = out.stdout.strip().splitlines()[-1] if out.stdout.strip() else ""
    m = SUMMARY.match(line)
    if out.returncode != 0 or m is None:
        sys.exit(f"play_timing: bag play failed ({out.returncode}):\n{out.stdout[-2000:]}{out.stderr[-2000:]}")
    n, wall, p50, p99, mx, behind = m.groups()
    return {"messages": int(n), "wall_s": float(wall), "p50_ms": float(p50), "p99_ms": float(p99),
            "max_ms": float(mx), "reader_behind": int(behind or 0), "load": os.getloadavg()[0]}


@command
def main(argv=None) -> int:
    ap = parser("python -m benchmarks.play_timing", __doc__.split("\n")[0],
                ["python -m benchmarks.play_timing",
                 "python -m benchmarks.play_timing --bag out/bag --runs 5 --subscriber"])
    ap.add_argument("--bag", type=Path, default=None, help="the bag to play (default: record a sim-clock one)")
    add_duration(ap, 10.0, "simulated seconds of the bag recorded when no --bag names one", MIN_DURATION_S,
                 MIN_DURATION_WHY)
    ap.add_argument("--runs", type=int, default=3, help="how many times to play it")
    ap.add_argument("--subscriber", action="store_true", help="play into a recorder of every topic")
    add_output(ap, "play_timing", help="directory for the recorded bag (when no --bag)")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error(f"--runs {args.runs} is out of range: at least 1")
    domain = 150 + os.getpid() % 50  # above the tests' 1-101
    output_dir(ap, args)
    bag = args.bag or record_bag(args.output, domain, args.duration)
    results = []
    with tempfile.TemporaryDirectory() as scratch:
        for i in range(args.runs):
            r = play_once(bag, domain + 1 + i % 40, args.subscriber, Path(scratch))
            results.append(r)
            print(f"run {i + 1}: {r['messages']} messages in {r['wall_s']:.1f} s; send - due: p50 {r['p50_ms']:.3f} ms, "
                  f"p99 {r['p99_ms']:.3f} ms, max {r['max_ms']:.3f} ms, reader behind {r['reader_behind']}x  (load average {r['load']:.2f})", flush=True)
    worst = max(results, key=lambda r: r["p99_ms"])
    print(f"play_timing: worst p99 {worst['p99_ms']:.3f} ms (target 1 ms at rate 1), its max "
          f"{worst['max_ms']:.3f} ms; {'into a recorder' if args.subscriber else 'no subscriber'}", flush=True)
    print(wrote("play_timing", args.output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
