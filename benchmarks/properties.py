"""Benchmark: the property tests of tests/test_properties.py with 10,000 examples per target.

Standalone script: ``python benchmarks/properties.py [--examples 10000] [-k EXPR]``.
Runs pytest on ``tests/test_properties.py`` with the hypothesis profile ``topomap-bench``
(selected by the environment variable ``TOPOMAP_HYPOTHESIS_PROFILE``), then prints per target
the passing / failing / invalid example counts and the time hypothesis spent, the load average
(the machine is shared), and the failures pytest reported. Exit code: pytest's.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import load  # noqa: E402

_TEST = re.compile(r"^(tests/test_properties\.py::\S+):\s*$")
_PHASE = re.compile(r"- during (\w+) phase \(([\d.]+) seconds\)")
_COUNTS = re.compile(r"- (\d+) passing\b.*?, (\d+) failing\b.*?,(?: and)? (\d+) invalid")
_STOP = re.compile(r"- Stopped because (.*)")


def parse_statistics(text: str) -> dict[str, dict]:
    """Per test: examples passing / failing / invalid (summed over phases), seconds, stop reason."""
    stats: dict[str, dict] = {}
    current = None
    for line in text.splitlines():
        s = line.strip()
        m = _TEST.match(s)
        if m:
            current = stats.setdefault(m.group(1).split("::", 1)[1],
                                       {"passing": 0, "failing": 0, "invalid": 0, "seconds": 0.0, "stop": ""})
            continue
        if current is None:
            continue
        if (m := _PHASE.search(s)):
            current["seconds"] += float(m.group(2))
        elif (m := _COUNTS.search(s)):
            current["passing"] += int(m.group(1))
            current["failing"] += int(m.group(2))
            current["invalid"] += int(m.group(3))
        elif (m := _STOP.search(s)):
            current["stop"] = m.group(1)
    return stats


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--examples", type=int, default=10_000, help="examples per target (default 10000)")
    ap.add_argument("-k", default=None, help="pytest -k expression to run only some targets")
    args = ap.parse_args()
    env = dict(os.environ, TOPOMAP_HYPOTHESIS_PROFILE="topomap-bench",
               TOPOMAP_HYPOTHESIS_EXAMPLES=str(args.examples))
    cmd = [sys.executable, "-m", "pytest", "tests/test_properties.py", "-q", "-p", "no:cacheprovider",
           "--hypothesis-show-statistics", "-rfE"]
    if args.k:
        cmd += ["-k", args.k]
    print(f"start: {load()}")
    print("running:", " ".join(cmd[2:]), f"(max_examples={args.examples})", flush=True)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    out = proc.stdout + proc.stderr
    stats = parse_statistics(out)
    width = max([len(n) for n in stats] + [6])
    print(f"\n{'target':<{width}}  {'passing':>8}  {'failing':>7}  {'invalid':>7}  {'seconds':>8}  stopped because")
    total = 0
    for name, st in stats.items():
        total += st["passing"]
        print(f"{name:<{width}}  {st['passing']:>8}  {st['failing']:>7}  {st['invalid']:>7}  "
              f"{st['seconds']:>8.1f}  {st['stop']}")
    print(f"\n{len(stats)} targets, {total} passing examples in all, {wall:.0f} s wall")
    summary = [ln for ln in out.splitlines() if re.search(r"\d+ (passed|failed)", ln)]
    print("pytest:", summary[-1].strip("= ") if summary else "(no summary)")
    if proc.returncode != 0:
        # The falsifying examples can be long (a whole model): print where and what failed.
        keep = re.compile(r"^(FAILED|ERROR) |^_{3,} .* _{3,}$|^\S+\.py:\d+: \w+|reproduce_failure|^E +\w*(Error|Exception)\b")
        print("\nFAILURES:")
        for line in out.splitlines():
            if keep.search(line):
                print("  " + line[:300])
    print(f"end: {load()}")
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
