"""`make bench`: every benchmark in one invocation, then one table of all their targets.

Runs each script below in turn (its output shown as it comes), keeps its target lines (those
with PASS or MISS: benchmarks/targets.py's format, or any line a script prints with the
word) and ends with the table of them all, grouped by script, and the count of PASS and
MISS. Exit status 1 if a script failed (its row says so), else 0: a MISS is a measurement,
not an error.

    .venv/bin/python benchmarks/bench_all.py [--quick]
"""

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

from targets import PREFIX

HERE = Path(__file__).resolve().parent
# (script, its arguments, its arguments with --quick)
SCRIPTS = [
    ("core_speed.py", [], ["--frames", "60"]),
    ("channel_speed.py", [], []),
    ("shim_overhead.py", [], ["--count", "500"]),
    ("graph_speed.py", ["--repeat", "3"], ["--duration", "10"]),
    ("sweep_speed.py", [], ["--seeds", "4"]),
    ("live_overhead.py", [], ["--duration", "5"]),
]
VERDICT = re.compile(r"\b(PASS|MISS)\b")


def run(script: str, args: list[str]) -> tuple[int, list[str], float]:
    """Run one script, echoing its output; (exit status, its target lines, seconds)."""
    print(f"=== {script} {' '.join(args)}".rstrip(), flush=True)
    start = time.monotonic()
    proc = subprocess.Popen([sys.executable, str(HERE / script), *args],
                            stdout=subprocess.PIPE, text=True, bufsize=1)
    lines = []
    for line in proc.stdout:
        sys.stdout.write(line)
        sys.stdout.flush()
        if VERDICT.search(line):
            lines.append(line.strip().removeprefix(PREFIX))
    return proc.wait(), lines, time.monotonic() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="fewer frames, messages, seeds and simulated seconds")
    args = parser.parse_args()
    results = []
    for script, full, quick in SCRIPTS:
        results.append((script, *run(script, quick if args.quick else full)))
    print("\n=== every target, from this invocation (ratios measured within one run each)")
    failed = False
    for script, status, lines, seconds in results:
        print(f"{script} ({seconds:.0f} s)" + ("" if status == 0 else
                                               f": FAILED, exit status {status}"))
        failed |= status != 0
        for line in lines:
            print(f"  {line}")
        if not lines and status == 0:
            print("  (no target lines: print them with benchmarks/targets.py)")
    every = [line for _, _, lines, _ in results for line in lines]
    passed = sum(VERDICT.search(line).group(1) == "PASS" for line in every)
    print(f"{passed} PASS, {len(every) - passed} MISS")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
