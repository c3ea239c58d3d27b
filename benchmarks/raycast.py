"""Throughput of the exact ray caster (topomap.raycast).

Run: ``python benchmarks/raycast.py`` (optionally ``--runs N``). Prints beams/s of the
numba kernel on a synthetic 1000 x 1000 floor plan (~450k free cells at 0.05 m) and on
the IPA ``office_c.png`` map, on 2 threads and on 1 (median of N runs after a warm-up),
next to the pure-numpy reference caster on a sample of cells (default 10:
it costs ~3 s per cell on these maps; ``--naive-cells 200`` for a larger sample). The machine is shared:
the load average is printed at start and end.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numba
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from topomap.raycast import cast_scans, iter_scan_blocks  # noqa: E402
from tests.naive_raycast import naive_scans  # noqa: E402

OFFICE_C = Path(__file__).resolve().parents[1].parent / "shared/data/ipa/maps/office_c.png"
RESOLUTION = 0.05
N_BEAMS = 360
MAX_RANGE = 30.0


def synthetic_floor_plan(seed: int = 0) -> np.ndarray:
    """(1000, 1000) bool blocking grid: rooms off three corridors, ~450k free cells."""
    rng = np.random.default_rng(seed)
    n, wall, size, top = 1000, 4, 720, 140          # 0.2 m walls, 36 m square building
    blocking = np.ones((n, n), dtype=bool)
    inner = blocking[top:top + size, top:top + size]   # a view
    inner[wall:-wall, wall:-wall] = False
    mid = size // 2
    corridors = [(216, 264), (456, 504)]              # horizontal, 2 m wide + walls
    bands = [(wall, 216), (264, 456), (504, size - wall)]
    for r0, r1 in corridors:
        inner[r0:r0 + wall, :] = True
        inner[r1 - wall:r1, :] = True
        inner[r0:r1, mid - 20:mid + 20] = False      # crossing with the vertical corridor
    for r0, r1 in bands:
        # vertical corridor walls (2 m corridor at the middle) inside this band
        inner[r0:r1, mid - 20 - wall:mid - 20] = True
        inner[r0:r1, mid + 20:mid + 20 + wall] = True
        for x_lo, x_hi in ((wall, mid - 20 - wall), (mid + 20 + wall, size - wall)):
            x = x_lo
            while x < x_hi:
                x1 = min(x + int(rng.integers(90, 150)), x_hi)
                if x_hi - x1 < 60:
                    x1 = x_hi
                if x1 < x_hi:
                    inner[r0:r1, x1:x1 + wall] = True
                door = (x + x1) // 2 - 9                 # 0.9 m doors
                if r0 > wall:
                    inner[r0 - wall:r0, door:door + 18] = False
                if r1 < size - wall:
                    inner[r1:r1 + wall, door:door + 18] = False
                for _ in range(2):                       # furniture
                    rr = int(rng.integers(r0 + 15, r1 - 35))
                    cc = int(rng.integers(x + 10, max(x + 11, x1 - 40)))
                    inner[rr:rr + 16, cc:cc + 30] = True
                x = x1 + wall
    return blocking


def load_office_c() -> np.ndarray | None:
    if not OFFICE_C.exists():
        return None
    from PIL import Image
    grey = np.asarray(Image.open(OFFICE_C).convert("L"))
    return grey < 250


def time_kernel(blocking, rows, cols, threads, runs):
    numba.set_num_threads(threads)
    times = []
    for i in range(runs + 1):
        t0 = time.perf_counter()
        for _, block in iter_scan_blocks(blocking, rows, cols, resolution=RESOLUTION,
                                         n_beams=N_BEAMS, max_range=MAX_RANGE):
            pass
        dt = time.perf_counter() - t0
        if i > 0:                      # first run is the warm-up
            times.append(dt)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--naive-cells", type=int, default=10,
                    help="cells for the reference caster (~3 s each on a 1000 x 1000 map)")
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()}")
    maps = [("synthetic 1000x1000", synthetic_floor_plan())]
    office = load_office_c()
    if office is None:
        print(f"(skipping office_c: {OFFICE_C} not found)")
    else:
        maps.append((f"office_c {office.shape[0]}x{office.shape[1]}", office))
    max_threads = numba.config.NUMBA_NUM_THREADS
    header = (f"{'map':<24}{'free cells':>11}{'threads':>8}{'time s':>9}"
              f"{'Mbeams/s':>10}{'naive kbeams/s':>16}{'speed-up':>10}")
    print(header)
    print("-" * len(header))
    rng = np.random.default_rng(0)
    for name, blocking in maps:
        rows, cols = np.nonzero(~blocking)
        n_beams_total = rows.size * N_BEAMS
        # reference on a sample, checked against the kernel while we are at it
        sample = rng.choice(rows.size, size=min(args.naive_cells, rows.size), replace=False)
        sample.sort()
        t0 = time.perf_counter()
        ref = naive_scans(blocking, rows[sample], cols[sample], resolution=RESOLUTION,
                          n_beams=N_BEAMS, max_range=MAX_RANGE)
        naive_rate = sample.size * N_BEAMS / (time.perf_counter() - t0)
        got = cast_scans(blocking, rows[sample], cols[sample], resolution=RESOLUTION,
                         n_beams=N_BEAMS, max_range=MAX_RANGE)
        err = float(np.max(np.abs(got - ref)))
        for threads in (2, 1):
            if threads > max_threads:
                continue
            dt = time_kernel(blocking, rows, cols, threads, args.runs)
            rate = n_beams_total / dt
            print(f"{name:<24}{rows.size:>11}{threads:>8}{dt:>9.3f}{rate / 1e6:>10.1f}"
                  f"{naive_rate / 1e3:>16.1f}{rate / naive_rate:>10.0f}")
        t0 = time.perf_counter()
        next(iter(iter_scan_blocks(blocking, rows[:1], cols[:1], resolution=RESOLUTION,
                                   n_beams=N_BEAMS, max_range=MAX_RANGE)))
        prep = time.perf_counter() - t0
        print(f"  max |kernel - naive| on {sample.size} cells: {err:.2e} m; "
              f"times include the per-call set-up (~{prep:.2f} s: clearance grids, templates)")
    numba.set_num_threads(max_threads)
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
