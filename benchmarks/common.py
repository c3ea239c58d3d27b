"""Helpers shared by the benchmark scripts: paths to ../shared data, timing, machine load."""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "ipa"
LABELED = SHARED / "labeled"
MAPS = SHARED / "maps"
PLANS = ROOT.parent / "shared" / "data" / "plans"
IPA_LEGEND = ROOT / "configs" / "legend_ipa.yaml"


def load() -> str:
    """The 1/5/15-minute load averages, for the report."""
    return "load average " + ", ".join(f"{v:.2f}" for v in os.getloadavg()) + f" on {os.cpu_count()} cores"


def median_time(fn, *, runs: int = 3, warmup: int = 1) -> float:
    """Median wall time of ``fn()`` over ``runs`` runs after ``warmup`` runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def ipa_yaml(image: Path, folder: Path) -> Path:
    """A map_server sidecar for a benchmark image (0.05 m, grey >= 250 free), in ``folder``."""
    text = (
        f"image: {image}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.02\nfree_thresh: 0.02\nmode: trinary\n"
    )
    path = folder / (image.stem + ".yaml")
    path.write_text(text)
    return path
