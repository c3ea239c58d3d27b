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


# Predicted-class colours for the error pictures (room, corridor, doorway).
_WRONG = ((31, 119, 180), (255, 127, 14), (214, 39, 40))
_RIGHT = ((190, 210, 235), (255, 220, 180), (250, 190, 190))


def paint_errors(pred, truth):
    """RGB (H, W, 3): correct cells in a light tint of their class, errors in the predicted class."""
    import numpy as np

    wrong, right = np.array(_WRONG, dtype=np.uint8), np.array(_RIGHT, dtype=np.uint8)
    out = np.zeros(truth.shape + (3,), dtype=np.uint8)
    ok = (truth >= 0) & (pred == truth)
    bad = (truth >= 0) & (pred != truth) & (pred >= 0)
    out[ok] = right[truth[ok]]
    out[bad] = wrong[pred[bad]]
    return out


class RateTable:
    """Per-map per-cell rates with per-class recall, then the mean over maps, the pooled rate
    and the confusion matrix summed over the maps (benchmarks/real_rates.py, plans.py).

    ``stages`` name extra rate columns printed before the final rate (e.g. raw, relax); a row
    gives their labels rasters to :meth:`add`."""

    def __init__(self, classes, *, name_width: int = 28, stages=(), suffix: str = ""):
        import numpy as np

        self.classes = list(classes)
        self.k = len(self.classes)
        self.w = int(name_width)
        self.stages = tuple(stages)
        self.total = np.zeros((self.k, self.k), dtype=np.int64)
        self.rates: list[float] = []
        print(f"{'map':{self.w}s} {'cells':>8s} " + "".join(f"{s[:6]:>7s}" for s in self.stages)
              + f"{'rate %':>7s} " + " ".join(f"{c[:8]:>8s}" for c in self.classes)
              + "   (recall % per class)" + suffix)

    def add(self, name: str, pred, truth, *, stages=(), suffix: str = ""):
        """Score one map's ``pred`` against ``truth`` (−1 = no sample) and print its row;
        returns the :class:`topomap.evaluate.LabelScore`."""
        from topomap.evaluate import label_rates

        score = label_rates(pred, truth, n_classes=self.k)
        self.total += score.confusion
        self.rates.append(score.rate)
        rec = [score.confusion[c, c] / max(score.confusion[c].sum(), 1) for c in range(self.k)]
        st = "".join(f"{100 * label_rates(s, truth, n_classes=self.k).rate:7.1f}" for s in stages)
        print(f"{name:{self.w}s} {score.n_cells:8d} {st}{100 * score.rate:7.2f} "
              + " ".join(f"{100 * r:8.1f}" for r in rec) + suffix, flush=True)
        return score

    def summary(self):
        """Print the mean, the pooled rate and the summed confusion; return ``(mean, confusion)``."""
        import numpy as np

        mean = float(np.mean(self.rates)) if self.rates else float("nan")
        pooled = np.trace(self.total) / max(self.total.sum(), 1)
        print(f"{'mean over maps':{self.w}s} {'':8s} {'':{7 * len(self.stages)}s}{100 * mean:7.2f}   "
              f"(pooled over cells {100 * pooled:.2f})")
        print("confusion summed over maps (rows truth, columns predicted):", ", ".join(self.classes))
        for i, (c, row) in enumerate(zip(self.classes, self.total)):
            print(f"  {c:10s} " + " ".join(f"{v:9d}" for v in row) + f"   recall {100 * row[i] / max(row.sum(), 1):.1f} %")
        return mean, self.total
