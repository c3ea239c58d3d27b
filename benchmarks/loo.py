"""Leave-one-map-out place classification on the seven labelled benchmark maps.

Train on six of ``../shared/data/ipa/labeled/``, classify every labelled free cell of the
seventh with the raw decision list (no relaxation), report the per-cell rate per map, the
mean, and the summed confusion matrix. Issue target: mean >= 90 % (the paper: 86.0 % when
moving to an unseen building).

    python benchmarks/loo.py [--samples N] [--rounds T] [--maps a,b]
    python benchmarks/loo.py --extra 'build/train/*_labels.png'   # + the 96 synthetic buildings

With ``--extra`` every fold also trains on the given labelled maps (``make bench`` passes the
96 synthetic buildings of the default model, ``make build/train/.done``); the held-out map
stays unseen either way.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1]))

from benchmarks.common import IPA_LEGEND, LABELED, load  # noqa: E402


def classify_labelled(m, model, config, *, cells=None) -> np.ndarray:
    """Raw decision-list labels (H, W) of a labelled map's free cells, or of ``cells``
    ``(rows, cols)`` only (−1 elsewhere)."""
    from topomap.training import map_features

    rows, cols = np.nonzero(m.free) if cells is None else cells
    X = map_features(m.free, rows, cols, resolution=m.resolution, config=config, spec=model.features)
    pred = np.full(m.labels.shape, -1, dtype=np.int16)
    pred[rows, cols] = np.argmax(model.histogram(X), axis=1)
    return pred


def main() -> None:
    from topomap.config import load_config
    from topomap.evaluate import label_rates
    from topomap.legend import load_legend
    from topomap.training import read_labelled_map, train_model

    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=None)
    ap.add_argument("--rounds", type=int, default=None)
    ap.add_argument("--order", default=None)
    ap.add_argument("--maps", default=None, help="comma-separated stems to hold out (default: all)")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--save-models", default=None, help="folder: write each fold's model as <held-out>.json")
    ap.add_argument("--extra", action="append", default=[],
                    help="extra labelled training maps (default legend), e.g. synthetic buildings")
    args = ap.parse_args()
    overrides = list(args.set)
    if args.samples:
        overrides.append(f"training.n_samples={args.samples}")
    if args.rounds:
        overrides.append(f"boosting.n_rounds={args.rounds}")
    if args.order:
        overrides.append(f"boosting.order={args.order}")
    config = load_config(None, overrides)
    legend = load_legend(IPA_LEGEND)
    paths = sorted(LABELED.glob("*.png"))
    maps = [read_labelled_map(p, legend) for p in paths]
    print(f"# leave-one-map-out, {load()}")
    print(f"# samples {config.training.n_samples}, T {config.boosting.n_rounds}, order {config.boosting.order}")
    held = args.maps.split(",") if args.maps else [m.name for m in maps]
    extra = []
    for pattern in args.extra:
        # Extra maps are painted with the default legend; relabel them into the IPA legend's classes.
        default = load_legend(None)
        for p in sorted(Path().glob(pattern)) if not Path(pattern).is_absolute() else sorted(Path("/").glob(pattern[1:])):
            x = read_labelled_map(p, default)
            extra.append(x)
    if extra:
        print(f"# plus {len(extra)} extra training maps")
    total = np.zeros((len(legend.classes),) * 2, dtype=np.int64)
    rates = []
    print(f"{'held-out map':32s} {'cells':>8s} {'rate %':>7s} {'train s':>8s} {'order'}")
    for i, m in enumerate(maps):
        if m.name not in held:
            continue
        t = time.perf_counter()
        model, report = train_model([x for j, x in enumerate(maps) if j != i] + extra, legend, config)
        if args.save_models:
            Path(args.save_models).mkdir(parents=True, exist_ok=True)
            (Path(args.save_models) / f"{m.name}.json").write_bytes(model.to_bytes())
        dt = time.perf_counter() - t
        pred = classify_labelled(m, model, config)
        score = label_rates(pred, m.labels, n_classes=len(legend.classes))
        total += score.confusion
        rates.append(score.rate)
        order = " > ".join(model.decision_list.classes)
        print(f"{m.name:32s} {score.n_cells:8d} {100 * score.rate:7.2f} {dt:8.1f} {order}", flush=True)
    print(f"{'mean':32s} {'':8s} {100 * np.mean(rates):7.2f}")
    print("confusion (rows truth, columns predicted):", ", ".join(legend.classes))
    for c, row in zip(legend.classes, total):
        recall = row[legend.classes.index(c)] / max(row.sum(), 1)
        print(f"  {c:10s} " + " ".join(f"{v:9d}" for v in row) + f"   recall {100 * recall:.1f} %")
    print(f"# {load()}")


if __name__ == "__main__":
    main()
