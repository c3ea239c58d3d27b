"""Throughput of the laser features, alone and behind the ray caster.

    .venv/bin/python benchmarks/features.py [--scans 40000] [--cells 50000] [--runs 3]

Prints a table of scans/s (median of ``--runs`` runs after a warm-up) for 1 and 2 numba
threads: features alone on realistic scans (random rectangular rooms with pillars,
noise and grid quantisation), and ray casting + features on a 1000 × 1000 synthetic floor
plan (0.05 m cells, rooms along corridors), streamed block by block as the pipeline does.
The machine is shared: the load average is printed at the start and at the end.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numba
import numpy as np

from topomap.features import FeatureSpec, compute_features


def room_scans(rng: np.random.Generator, n: int, m: int = 360, max_range: float = 30.0) -> np.ndarray:
    """Scans from random points in random rectangular rooms, half of them with a pillar."""
    theta = 2 * np.pi * np.arange(m) / m
    c, s = np.cos(theta), np.sin(theta)
    w = rng.uniform(2.0, 40.0, (n, 1))
    h = rng.uniform(1.5, 12.0, (n, 1))
    px = rng.uniform(0.1, 0.9, (n, 1)) * w
    py = rng.uniform(0.1, 0.9, (n, 1)) * h
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 0, (w - px) / c, np.where(c < 0, -px / c, np.inf))
        ty = np.where(s > 0, (h - py) / s, np.where(s < 0, -py / s, np.inf))
    r = np.minimum(tx, ty)
    ox, oy = rng.uniform(-3, 3, (n, 1)), rng.uniform(-3, 3, (n, 1))
    rad = np.where(rng.random((n, 1)) < 0.5, rng.uniform(0.1, 0.5, (n, 1)), 0.0)
    b = ox * c + oy * s
    disc = b * b - (ox * ox + oy * oy - rad * rad)
    near = b - np.sqrt(np.maximum(disc, 0.0))
    r = np.where((disc > 0) & (near > 0), np.minimum(r, near), r)
    r = r + rng.normal(0.0, 0.01, r.shape)
    r = np.round(r / 0.05) * 0.05
    return np.clip(r, 0.0, max_range)


def floor_plan(size: int = 1000, seed: int = 0) -> np.ndarray:
    """(size, size) bool blocking grid: a corridor cross, rooms with doors, some furniture."""
    rng = np.random.default_rng(seed)
    blocked = np.zeros((size, size), dtype=bool)
    blocked[:4], blocked[-4:], blocked[:, :4], blocked[:, -4:] = True, True, True, True
    mid = size // 2
    corridor = 40  # 2 m at 0.05 m
    for lo in range(0, size, 120):  # room walls on both sides of the horizontal corridor
        blocked[: mid - corridor, lo : lo + 3] = True
        blocked[mid + corridor :, lo : lo + 3] = True
    blocked[mid - corridor : mid - corridor + 3] = True
    blocked[mid + corridor : mid + corridor + 3] = True
    for lo in range(60, size, 120):  # doors from the corridor
        blocked[mid - corridor : mid - corridor + 3, lo : lo + 18] = False
        blocked[mid + corridor : mid + corridor + 3, lo : lo + 18] = False
    for _ in range(150):  # furniture
        r, c = rng.integers(10, size - 30, 2)
        blocked[r : r + rng.integers(5, 25), c : c + rng.integers(5, 25)] = True
    return blocked


def median_rate(fn, n_items: int, runs: int) -> tuple[float, float]:
    """(items per wall-clock second, items per CPU second of this process), medians.

    On a shared machine the CPU-time rate is the steadier one: it does not count the
    time the threads spent waiting for a core.
    """
    fn()  # warm-up (compilation, caches)
    wall, cpu = [], []
    for _ in range(runs):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return n_items / statistics.median(wall), n_items / statistics.median(cpu)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scans", type=int, default=40_000, help="scans for the features-alone rows")
    ap.add_argument("--cells", type=int, default=50_000, help="free cells for the ray casting rows")
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args(argv)

    print(f"load average at start: {os.getloadavg()}")
    spec = FeatureSpec()
    rng = np.random.default_rng(0)
    scans = room_scans(rng, args.scans)
    max_threads = numba.config.NUMBA_NUM_THREADS
    threads = [t for t in (1, 2) if t <= max_threads]
    rows_out = []

    for t in threads:
        numba.set_num_threads(t)
        rate = median_rate(lambda: compute_features(scans, spec=spec), len(scans), args.runs)
        rows_out.append((f"features only, random rooms ({len(scans)} scans)", t, rate, ""))

    try:
        from topomap.raycast import iter_scan_blocks
    except ImportError as exc:  # the ray caster is optional for this benchmark
        rows_out.append(("ray casting + features, 1000x1000 plan", 0, (float("nan"),) * 2, f"skipped: {exc}"))
    else:
        blocking = floor_plan()
        free_r, free_c = np.nonzero(~blocking)
        pick = np.sort(rng.choice(free_r.size, size=min(args.cells, free_r.size), replace=False))
        rows, cols = free_r[pick], free_c[pick]

        def cast_only():
            for _, ranges in iter_scan_blocks(blocking, rows, cols, resolution=0.05):
                pass

        def cast_and_features():
            for _, ranges in iter_scan_blocks(blocking, rows, cols, resolution=0.05):
                compute_features(ranges, spec=spec)

        for t in threads:
            numba.set_num_threads(t)
            label = f"{rows.size} of {free_r.size} free cells"
            rate = median_rate(cast_only, rows.size, args.runs)
            rows_out.append(("ray casting only, 1000x1000 plan", t, rate, label))
            rate = median_rate(cast_and_features, rows.size, args.runs)
            rows_out.append(("ray casting + features, 1000x1000 plan", t, rate, label))

    width = max(len(r[0]) for r in rows_out)
    print(f"{'what':<{width}}  threads  {'scans/s':>10}  {'scans/CPU-s':>11}  note")
    for what, t, (rate, cpu_rate), note in rows_out:
        rate_txt = f"{rate:>10,.0f}  {cpu_rate:>11,.0f}" if np.isfinite(rate) else f"{'-':>10}  {'-':>11}"
        print(f"{what:<{width}}  {t:>7}  {rate_txt}  {note}")
    print(f"load average at end: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
