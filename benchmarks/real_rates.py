"""Raw per-cell classification rate of trained models on the seven real labelled maps.

For each MODEL: classify every labelled free cell of each map in
``../shared/data/ipa/labeled/`` with the raw decision list (argmax, no relaxation) and report
the rate per map, the mean over maps, per-class recall and the confusion matrix summed over
the maps. Issue 5 target for the shipped default model: mean >= 88 % (paper: 86 % on an
unseen building).

    python benchmarks/real_rates.py MODEL [MODEL...] [--maps a,b] [--paint DIR]

``--paint DIR`` writes, per model and map, an RGB picture of the errors
(``DIR/<model>__<map>.png``: correct cells light, wrong cells in the colour of the predicted
class, walls black).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import IPA_LEGEND, LABELED, RateTable, load, paint_errors  # noqa: E402
from benchmarks.loo import classify_labelled  # noqa: E402

def classify_some(m, model, config, fraction: float, *, seed: int = 0) -> np.ndarray:
    """``classify_labelled`` on a random ``fraction`` of the free cells (−1 on the others)."""
    rows, cols = np.nonzero(m.free)
    keep = np.sort(np.random.default_rng(seed).choice(len(rows), size=max(1, int(fraction * len(rows))),
                                                      replace=False))
    return classify_labelled(m, model, config, cells=(rows[keep], cols[keep]))


def main(argv: list[str] | None = None) -> None:
    from PIL import Image

    from topomap.config import load_config
    from topomap.legend import load_legend
    from topomap.model import load_model
    from topomap.training import read_labelled_map

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="+", type=Path)
    ap.add_argument("--maps", default=None, help="comma-separated stems (default: all seven)")
    ap.add_argument("--paint", type=Path, default=None, help="folder for error pictures")
    ap.add_argument("--fraction", type=float, default=1.0,
                    help="classify only this random share of each map's cells (quick look; default all)")
    args = ap.parse_args(argv)

    legend = load_legend(IPA_LEGEND)
    classes = legend.classes
    k = len(classes)
    paths = sorted(LABELED.glob("*.png"))
    if args.maps:
        keep = set(args.maps.split(","))
        paths = [p for p in paths if p.stem in keep or p.stem.removeprefix("training_") in keep]
    maps = [read_labelled_map(p, legend) for p in paths]
    print(f"# real labelled maps: {len(maps)}; {load()}")
    summary = []
    for mp in args.models:
        model = load_model(mp)
        if tuple(model.classes) != tuple(classes):
            raise SystemExit(f"{mp}: model classes {model.classes} differ from the legend's {classes}")
        # Scan settings come from the model; features are the model's own spec.
        config = load_config(None, [f"scan.n_beams={model.scan['n_beams']}",
                                    f"scan.max_range_m={model.scan['max_range_m']}"])
        t0 = time.perf_counter()
        print(f"\n## {mp}")
        table = RateTable(classes, name_width=28)
        for m in maps:
            pred = classify_labelled(m, model, config) if args.fraction >= 1.0 else \
                classify_some(m, model, config, args.fraction)
            truth = m.labels if args.fraction >= 1.0 else np.where(pred >= 0, m.labels, -1).astype(np.int16)
            table.add(m.name, pred, truth)
            if args.paint:
                args.paint.mkdir(parents=True, exist_ok=True)
                Image.fromarray(paint_errors(pred, truth)).save(args.paint / f"{mp.stem}__{m.name}.png")
        mean, _total = table.summary()
        rates = table.rates
        print(f"# {time.perf_counter() - t0:.1f} s; {load()}")
        summary.append((mp, mean, rates))
    if len(summary) > 1:
        print("\n## summary (mean %, then per map)")
        print(f"{'model':40s} {'mean':>6s} " + " ".join(f"{m.name.removeprefix('training_')[:9]:>9s}" for m in maps))
        for mp, mean, rates in summary:
            print(f"{str(mp)[-40:]:40s} {100 * mean:6.2f} " + " ".join(f"{100 * r:9.2f}" for r in rates))
    print(f"# {load()}")


if __name__ == "__main__":
    main()
