"""Warm build speed against a baseline commit, in the same run (issue 17 goal 2).

    python benchmarks/speed.py [--baseline COMMIT] [--maps a,b,...] [--runs 3] [--no-large]
                               [--set scan.exact=true] [--no-bytecode]

For each map, the whole command ``topomap build MAP -o G --doors-as-edges --segments S -q``
(start-up, loading, the build, writing) runs as its own process, this tree and the baseline
commit (a temporary ``git worktree``, run with this venv's Python) in turn, ``--runs`` times
after one untimed warm-up each (numba's cache), so that a busy neighbour slows both alike.
Per run: wall seconds, CPU seconds (user + system, all threads) and the process's peak
resident memory. Then the build stages in one process per tree (each map built once untimed,
then ``--runs`` times): wall and CPU seconds of every stage (places, classify, relax, doors,
regions + correction, region classes, graph). Medians; the load average before each run.
Before the runs each tree's package is compiled to bytecode (``python -m compileall``), as
any install does (pip writes it for an installed package; an editable install writes it at the
first import): with ``PYTHONDONTWRITEBYTECODE`` set, as on the shared machine, no command would
ever write it, and each one compiled topomap's ~35 modules from source first (~0.15 CPU-s of
the demo map's 1.8 s command: 5 runs each, alternating, load 3.3-3.6). ``--no-bytecode`` leaves
the trees as they are.
Maps: the shared benchmark plans (``../shared/data/ipa/maps``; default the largest, office_c,
and two furnished ones) and the 2050 × 2314 map of ``benchmarks/large.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import MAPS, ROOT, ipa_yaml, load  # noqa: E402

#: The commit before the coarse-lattice classification (issue 17): main at 383268a.
BASELINE = "383268a"
DEFAULT_MAPS = ("office_c", "office_e_furnitures", "lab_ipa_furnitures")

#: Runs inside the measured tree: builds the maps given on argv (``--stages``), prints JSON.
STAGE_DRIVER = r"""
import json, sys, time
import topomap.pipeline as P
from topomap.config import load_config
from topomap.grid import load_map
from topomap.model import load_model

cpu = {}
def timed(name, fn):
    def run(*a, **k):
        c = time.process_time()
        try:
            return fn(*a, **k)
        finally:
            cpu[name] = cpu.get(name, 0.0) + time.process_time() - c
    return run

# every stage function the pipeline calls (those a tree lacks are skipped)
import importlib
for name, mod, attr in [("places", "topomap.hygiene", "find_places"), ("classify", "topomap.pipeline", "classify_cells"),
                        ("relax", "topomap.relaxation", "relax_field"), ("correct", "topomap.regions", "correct_labels"),
                        ("doors", "topomap.doors", "detect_doors"), ("find_regions", "topomap.regions", "find_regions"),
                        ("region_classes", "topomap.region_classes", "apply_region_classes"),
                        ("graph", "topomap.graph", "build_graph"), ("node_segments", "topomap.pipeline", "node_segments")]:
    try:
        m = importlib.import_module(mod)
    except ImportError:
        continue
    if hasattr(m, attr):
        setattr(m, attr, timed(name, getattr(m, attr)))
runs = int(sys.argv[1])
sets = json.loads(sys.argv[2])
model = load_model(None)
config = load_config(None, sets)
for path in sys.argv[3:]:
    grid = load_map(path)
    rows = []
    for i in range(runs + 1):
        cpu.clear()
        t, c = time.perf_counter(), time.process_time()
        r = P.build(grid, model, config, doors_as_edges=True)
        wall, total = time.perf_counter() - t, time.process_time() - c
        if i:
            rows.append({"wall": dict(r.seconds, build=wall), "cpu": dict(cpu, build=total)})
    print(json.dumps({"map": path, "runs": rows}), flush=True)
"""


def worktree(commit: str, where: Path) -> Path:
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(where), commit],
                   check=True, capture_output=True, text=True)
    return where


def command(tree: Path, yaml: Path, out: Path, sets: list[str]) -> tuple[float, float, float]:
    """(wall s, CPU s, peak RSS MB) of one whole build command run in ``tree``."""
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    env = dict(os.environ, PYTHONPATH=str(tree))
    argv = [sys.executable, "-c", "import sys; from topomap.cli import console_main; sys.argv[0] = 'topomap'; "
            "sys.exit(console_main())", "build", str(yaml), "-o", str(out / "g.graphml"), "--doors-as-edges",
            "--segments", str(out / "s.png"), "-q", *[a for s in sets for a in ("--set", s)]]
    t = time.perf_counter()
    proc = subprocess.Popen(argv, env=env, cwd=str(out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    err = proc.stderr.read().decode(errors="replace")
    proc.stderr.close()
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        sys.exit(f"{tree}: {yaml.name}: exit {proc.returncode}: {err.strip()[-1500:]}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024


def stages(tree: Path, yamls: list[Path], runs: int, sets: list[str]) -> dict[str, list[dict]]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    proc = subprocess.run([sys.executable, "-c", STAGE_DRIVER, str(runs), json.dumps(sets), *map(str, yamls)],
                          env=env, capture_output=True, text=True, cwd=tempfile.gettempdir())
    if proc.returncode != 0:
        sys.exit(f"{tree}: stage driver: {proc.stderr.strip()[-1500:]}")
    return {Path(d["map"]).stem: d["runs"] for d in map(json.loads, proc.stdout.splitlines())}


def med(xs) -> float:
    return statistics.median(xs) if xs else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=BASELINE, help=f"commit to compare with (default {BASELINE})")
    ap.add_argument("--maps", default=",".join(DEFAULT_MAPS), help="benchmark images (stems) in ../shared/data/ipa/maps")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--no-large", action="store_true", help="skip the 2050 x 2314 map")
    ap.add_argument("--no-stages", action="store_true", help="whole commands only")
    ap.add_argument("--set", action="append", default=[], help="a setting for this tree's runs (not the baseline's)")
    ap.add_argument("--no-bytecode", action="store_true",
                    help="do not compile the trees' modules to bytecode first (see the module docstring)")
    args = ap.parse_args()
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.baseline], check=True,
                         capture_output=True, text=True).stdout.strip()
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True).stdout.strip()
    print(f"# speed: this tree ({head}{', ' + ' '.join(args.set) if args.set else ''}) vs baseline {sha}; "
          f"{args.runs} runs; bytecode {'as found' if args.no_bytecode else 'compiled'} "
          f"(PYTHONDONTWRITEBYTECODE={os.environ.get('PYTHONDONTWRITEBYTECODE', '')!r}); {load()}")
    with tempfile.TemporaryDirectory(prefix="topomap-speed-") as tmp:
        tmp = Path(tmp)
        base = worktree(sha, tmp / "base")
        try:
            yamls = [ipa_yaml(MAPS / f"{name}.png", tmp) for name in args.maps.split(",") if name]
            if not args.no_large:
                from large import make_map

                big = tmp / "large"
                big.mkdir()
                yamls.append(make_map(big))
            trees = {"new": ROOT, "base": base}
            sets = {"new": args.set, "base": []}
            if not args.no_bytecode:  # as an install does (module docstring)
                for tree in trees.values():
                    subprocess.run([sys.executable, "-m", "compileall", "-q", str(tree / "topomap")], check=True,
                                   capture_output=True)
            for name, tree in trees.items():  # warm-up: numba's cache of each tree
                command(tree, yamls[0], tmp / f"warm-{name}", sets[name])
            whole: dict[tuple[str, str], list[tuple[float, float, float]]] = {}
            for y in yamls:
                for r in range(args.runs):
                    for name in (("new", "base") if r % 2 == 0 else ("base", "new")):
                        busy = load()
                        res = command(trees[name], y, tmp / f"out-{name}", sets[name])
                        whole.setdefault((y.stem, name), []).append(res)
                        print(f"  {y.stem:22s} {name:4s} run {r + 1}: {res[0]:6.2f} s wall {res[1]:6.2f} s CPU "
                              f"{res[2]:6.0f} MB  ({busy})", flush=True)
            print(f"\n## whole command (medians of {args.runs}): wall s, CPU s, peak RSS MB; new / base")
            print(f"{'map':22s} {'new wall':>8s} {'cpu':>6s} {'MB':>5s} | {'base wall':>9s} {'cpu':>6s} {'MB':>5s} | "
                  f"{'wall':>5s} {'cpu':>5s}")
            ratios = []
            for y in yamls:
                n, b = whole[(y.stem, "new")], whole[(y.stem, "base")]
                nw, nc, bw, bc = (med([x[i] for x in v]) for v, i in ((n, 0), (n, 1), (b, 0), (b, 1)))
                ratios.append((nw / bw, nc / bc, nw, bw))
                print(f"{y.stem:22s} {nw:8.2f} {nc:6.2f} {max(x[2] for x in n):5.0f} | {bw:9.2f} {bc:6.2f} "
                      f"{max(x[2] for x in b):5.0f} | {nw / bw:5.2f} {nc / bc:5.2f}")
            print(f"{'mean':22s} {statistics.mean(r[2] for r in ratios):8.2f} {'':6s} {'':5s} | "
                  f"{statistics.mean(r[3] for r in ratios):9.2f}   mean ratio wall "
                  f"{statistics.mean(r[0] for r in ratios):.2f}, CPU {statistics.mean(r[1] for r in ratios):.2f}")
            if not args.no_stages:
                per = {name: stages(tree, yamls, args.runs, sets[name]) for name, tree in trees.items()}
                print(f"\n## build stages in one process (medians of {args.runs}): wall / CPU s")
                for y in yamls:
                    for name in trees:
                        rows = per[name][y.stem]
                        keys = list(rows[0]["wall"]) + [k for k in rows[0]["cpu"] if k not in rows[0]["wall"]]
                        cells = []
                        for k in keys:
                            w = med([x["wall"][k] for x in rows if k in x["wall"]])
                            c = med([x["cpu"][k] for x in rows if k in x["cpu"]])
                            cells.append(f"{k} " + (f"{w:.2f}" if w == w else "-") + "/" + (f"{c:.2f}" if c == c else "-"))
                        print(f"{y.stem:22s} {name:4s} " + "  ".join(cells))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], capture_output=True)
    print(f"# {load()}")


if __name__ == "__main__":
    main()
