"""Batch throughput (maps per minute) on the 24 shared benchmark maps: one map at a time in
one call, ``-j 2`` (a local process pool), and ``--dask local:2`` (a distributed.LocalCluster).

    python benchmarks/batch.py [--repeat N] [--modes serial,j2,dask2]

Each run is the whole command (start-up, every map's graph and overlay, writing), on the
default model; the runs of a repetition go one after another in turn, so that a busy
neighbour slows all of them alike. Prints wall seconds, maps per minute, CPU seconds of the
command and its worker processes (user + system), and the load average before each run.
The outputs of the three ways are compared byte for byte.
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

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import MAPS, ipa_yaml, load  # noqa: E402

MODES = {"serial": [], "j2": ["-j", "2"], "dask2": ["--dask", "local:2"]}


def benchmark_maps(folder: Path) -> list[Path]:
    """Sidecar YAMLs for the 12 plain and 12 furnished benchmark maps."""
    names = sorted(p.name[: -len("_gt_segmentation.png")] for p in MAPS.glob("*_gt_segmentation.png"))
    images = [MAPS / f"{n}.png" for n in names] + [MAPS / f"{n}_furnitures.png" for n in names]
    return [ipa_yaml(img, folder) for img in images if img.exists()]


def run(mode: str, maps: list[Path], out: Path) -> tuple[float, float, int]:
    out.mkdir(exist_ok=True)
    exe = Path(sys.executable).parent / "topomap"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run([str(exe), "build", *map(str, maps), "-o", str(out), "--overlay", str(out),
                           "--doors-as-edges", "-q", *MODES[mode]], capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode != 0:
        sys.exit(f"{mode}: exit {proc.returncode}: {proc.stderr.strip()[-2000:]}")
    return wall, cpu, proc.returncode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--modes", default="serial,j2,dask2")
    args = ap.parse_args()
    modes = args.modes.split(",")
    with tempfile.TemporaryDirectory(prefix="topomap-batch-") as tmp:
        tmp = Path(tmp)
        maps = benchmark_maps(tmp)
        print(f"{len(maps)} maps; {os.cpu_count()} cores")
        # Not timed: compiles numba's kernels (or loads their cache) once.
        run("serial", maps[:1], tmp / "warmup")
        times: dict[str, list[tuple[float, float]]] = {m: [] for m in modes}
        outputs: dict[str, dict[str, bytes]] = {}
        for r in range(args.repeat):
            for mode in modes:
                out = tmp / f"out-{mode}"
                shutil.rmtree(out, ignore_errors=True)
                out.mkdir()
                before = load()
                wall, cpu, _ = run(mode, maps, out)
                times[mode].append((wall, cpu))
                print(f"run {r + 1} {mode:6s}: {wall:7.1f} s wall, {60 * len(maps) / wall:5.1f} maps/min, "
                      f"{cpu:7.1f} CPU-s  ({before})", flush=True)
                outputs[mode] = {p.name: p.read_bytes() for p in out.iterdir()}
        print()
        for mode in modes:
            walls = [w for w, _ in times[mode]]
            cpus = [c for _, c in times[mode]]
            w = statistics.median(walls)
            print(f"{mode:6s}: median {w:.1f} s ({60 * len(maps) / w:.1f} maps/min) over {len(walls)} runs, "
                  f"CPU median {statistics.median(cpus):.1f} s")
        first = outputs[modes[0]]
        same = all(o == first for o in outputs.values())
        print(f"outputs byte-identical across {', '.join(modes)}: {same} ({len(first)} files each)")
        print(f"after: {load()}")


if __name__ == "__main__":
    main()
