"""First run: the demo build (``make demo``'s) on a clean numba cache, against a baseline commit.

    python benchmarks/first_run.py [--baseline REV] [--repeat N] [--map maps/synth_000.yaml]

Each run is the whole command as a new user runs it, from process start to the written outputs:
``python -m topomap build MAP -o X.graphml --overlay .. --labels .. --segments ..``, in a fresh
``NUMBA_CACHE_DIR`` every time (cold: every kernel compiles), then once more on the cache the cold
run left (warm). The baseline is a ``git worktree`` of ``--baseline`` (default: the commit before
the compile-time work of issue 17) run with this same interpreter (``PYTHONPATH`` = the
worktree); baseline and this tree take turns, so a busy neighbour slows both alike. Prints the
median (and all runs) of wall and CPU seconds (user + system of the command), the load average
before each run, whether the one-line "compiling kernels" notice appeared once, and whether both
trees wrote the same graph.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: main before the compile-time work of issue 17 (the demo build then: ~93 s cold at load 1).
BASELINE = "383268a"
NOTICE = "topomap: compiling kernels for first use"


def run_build(tree: Path, map_path: Path, out: Path, cache: Path) -> dict:
    """One demo build with ``tree``'s topomap on the numba cache ``cache``."""
    out.mkdir(parents=True, exist_ok=True)
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_DISABLE_JIT", "VIRTUAL_ENV")}
    env["PYTHONPATH"] = str(tree)
    env["NUMBA_CACHE_DIR"] = str(cache)
    cmd = [sys.executable, "-m", "topomap", "build", str(map_path), "-o", str(out / "demo.graphml"),
           "--overlay", str(out / "overlay.png"), "--labels", str(out / "labels.png"),
           "--segments", str(out / "segments.png"), "--overwrite"]
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        sys.exit(f"{tree}: exit {proc.returncode}: {proc.stderr.strip()[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    notices = sum(1 for ln in proc.stderr.splitlines() if ln.startswith(NOTICE))
    return {"wall": wall, "cpu": cpu, "load": load, "notices": notices,
            "graph": (out / "demo.graphml").read_bytes()}


def _fmt(xs: list[float]) -> str:
    return f"{statistics.median(xs):6.1f} (" + ", ".join(f"{x:.1f}" for x in xs) + ")"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=BASELINE, help=f"commit to compare with (default {BASELINE})")
    ap.add_argument("--repeat", type=int, default=3, help="cold runs per tree (default 3)")
    ap.add_argument("--map", default="maps/synth_000.yaml", help="map, relative to each tree")
    ap.add_argument("--no-baseline", action="store_true", help="measure this tree only")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="topomap-first-run-") as tmp:
        tmp = Path(tmp)
        trees = {"this": ROOT}
        if not args.no_baseline:
            base = tmp / "baseline"
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), args.baseline],
                           check=True, capture_output=True)
            trees["baseline"] = base
        try:
            res: dict[str, dict[str, list]] = {k: {"cold": [], "cpu": [], "warm": [], "warm_cpu": [],
                                                   "load": [], "notices": [], "warm_notices": []} for k in trees}
            graphs = {}
            for i in range(args.repeat):
                for name, tree in (reversed(list(trees.items())) if i % 2 else trees.items()):
                    cache = tmp / f"cache-{name}-{i}"
                    cold = run_build(tree, tree / args.map, tmp / f"out-{name}-{i}", cache)
                    warm = run_build(tree, tree / args.map, tmp / f"out-{name}-{i}-warm", cache)
                    shutil.rmtree(cache, ignore_errors=True)
                    r = res[name]
                    r["cold"].append(cold["wall"])
                    r["cpu"].append(cold["cpu"])
                    r["warm"].append(warm["wall"])
                    r["warm_cpu"].append(warm["cpu"])
                    r["load"].append(cold["load"])
                    r["notices"].append(cold["notices"])
                    r["warm_notices"].append(warm["notices"])
                    graphs.setdefault(name, set()).update({cold["graph"], warm["graph"]})
                    print(f"{name:8s} run {i + 1}: cold {cold['wall']:.1f} s wall / {cold['cpu']:.1f} s CPU, "
                          f"warm {warm['wall']:.1f} s / {warm['cpu']:.1f} s CPU, load {cold['load']:.2f}, "
                          f"notice lines cold {cold['notices']} warm {warm['notices']}", flush=True)
        finally:
            if "baseline" in trees:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(trees["baseline"])],
                               capture_output=True)
    print(f"\ndemo build ({args.map}) from a clean numba cache, median (runs) of {args.repeat}; "
          f"{os.cpu_count()} cores")
    print(f"{'tree':10s} {'cold wall s':>22s} {'cold CPU s':>22s} {'warm wall s':>22s} {'load':>16s}")
    for name, r in res.items():
        label = name if name == "this" else f"{args.baseline}"
        print(f"{label:10s} {_fmt(r['cold']):>22s} {_fmt(r['cpu']):>22s} {_fmt(r['warm']):>22s} "
              f"{min(r['load']):.1f}-{max(r['load']):.1f}")
    r = res["this"]
    print(f"notice: cold runs {r['notices']} (want 1 each), warm runs {r['warm_notices']} (want 0)")
    for name, g in graphs.items():
        print(f"{name}: {'one graph, byte-identical cold and warm' if len(g) == 1 else f'{len(g)} different graphs!'}")
    if len(graphs) == 2:
        same = graphs["this"] == graphs["baseline"]
        print("this vs baseline graph:", "byte-identical" if same else "different")


if __name__ == "__main__":
    main()
