"""Start-up of the command line, measured as whole processes (what a user waits for): the median
wall time of ``--repeat`` fresh processes (default 7) each of

- ``busplan --help``;
- ``busplan check examples/u_road.toml``;
- ``python -c "import busplan"``;
- ``busplan plan examples/u_road.toml``: the first plan of a fresh process after set-up (kernels
  compiled by ``busplan warm-up``, loaded from the on-disk cache).

One untimed run of each comes first (the file cache). Targets (issue 15, this project's 2-core
machine): 0.3 s, 0.6 s, 0.4 s and 1.0 s. Run: ``.venv/bin/python benchmarks/bench_cli.py
[--repeat 7]`` from the repository root.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
EXAMPLE = "examples/u_road.toml"

#: (label, command, target [s])
CASES = (
    ("busplan --help", [str(BIN / "busplan"), "--help"], 0.3),
    (f"busplan check {EXAMPLE}", [str(BIN / "busplan"), "check", EXAMPLE], 0.6),
    ("import busplan", [sys.executable, "-c", "import busplan"], 0.4),
    (f"busplan plan {EXAMPLE} (first plan of a process)", [str(BIN / "busplan"), "plan", EXAMPLE], 1.0),
)


def wall_time(command: list[str]) -> float:
    """Wall time of one run of ``command`` [s]; raises if it fails."""
    t0 = time.perf_counter()
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({done.returncode}): {done.stderr.strip()}")
    return elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="timed runs per command (default 7)")
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    warm = subprocess.run([str(BIN / "busplan"), "warm-up"], cwd=ROOT, capture_output=True, text=True)
    print(warm.stdout.strip() or warm.stderr.strip())
    print(f"{platform.processor() or platform.machine()}, Python {platform.python_version()}")
    print(f"{'command':58s} {'median [s]':>10s} {'min':>6s} {'max':>6s} {'target':>7s}")
    for label, command, target in CASES:
        wall_time(command)
        times = [wall_time(command) for _ in range(args.repeat)]
        med = statistics.median(times)
        verdict = "met" if med <= target else "NOT met"
        print(f"{label:58s} {med:10.3f} {min(times):6.3f} {max(times):6.3f} {target:7.1f}  {verdict}")


if __name__ == "__main__":
    main()
