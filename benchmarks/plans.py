"""Per-cell place classes after the whole ``build`` pipeline: real school plans and painted maps.

Measured as a new user would: the default model (or ``--model``), ``build`` with the default
settings, and per cell the final labels (after relaxation, correction, geometric doors and,
when the model has them, region classes) against the truth. Two sets:

* ``plans``: the real school floor plans of ``../shared/data/plans/`` (``map.yaml`` +
  ``labels.png``, benchmark legend);
* ``painted``: the seven painted maps of ``../shared/data/ipa/labeled/`` (free = painted).

Per map: the rate at each stage (raw classifier, after relaxation, after correction + doors,
final), the final per-class recall and the region oracle (each final non-doorway region given
its majority true class: what a perfect region step would score); per set: the mean over maps, the pooled rate, the
per-class recall and the confusion matrix summed over the maps (issue 19 targets: plans
>= 90 % and room recall >= 90 %; painted maps >= 94 %, room recall >= 90 %).

    python benchmarks/plans.py [--model M] [--sets plans,painted] [--set KEY=VALUE]... [--paint DIR]

``--paint DIR`` writes an RGB picture of each map's final errors (``DIR/<set>__<map>.png``:
correct cells light, wrong cells in the colour of the predicted class).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import IPA_LEGEND, LABELED, PLANS, RateTable, load, paint_errors  # noqa: E402


def plan_maps():
    """``(name, grid, truth labels)`` of every plan folder (map.yaml + labels.png)."""
    from topomap.grid import load_map
    from topomap.legend import load_legend
    from topomap.training import read_labelled_map

    legend = load_legend(IPA_LEGEND)
    for folder in sorted(p for p in PLANS.iterdir() if (p / "map.yaml").is_file()):
        grid = load_map(folder / "map.yaml")
        truth = read_labelled_map(folder / "labels.png", legend).labels
        yield folder.name, grid, truth


def painted_maps():
    """``(name, grid, truth labels)`` of the painted maps: free = painted, everything else a wall."""
    from topomap.grid import FREE, OCCUPIED, grid_from_state
    from topomap.legend import load_legend
    from topomap.training import read_labelled_map

    legend = load_legend(IPA_LEGEND)
    for p in sorted(LABELED.glob("*.png")):
        m = read_labelled_map(p, legend)
        state = np.where(m.free, FREE, OCCUPIED).astype(np.uint8)
        yield m.name.removeprefix("training_"), grid_from_state(state, resolution=m.resolution, source=str(p)), m.labels


SETS = {"plans": plan_maps, "painted": painted_maps}


def region_oracle(regions, labels, truth, classes):
    """The ceiling of a region step: ``labels`` with every non-doorway region given the majority
    true non-doorway class of its cells (doorway regions and regions without truth unchanged)."""
    from topomap.region_classes import DOOR_CLASS, region_targets

    door = list(classes).index(DOOR_CLASS) if DOOR_CLASS in classes else -1
    target = region_targets(regions, truth, classes=classes)
    lab = np.asarray(regions.label, dtype=np.int64)
    new = np.where((lab != door) & (target >= 0), target, lab)
    lut = np.concatenate([[-1], new]).astype(np.int16)
    return np.where(regions.ids > 0, lut[regions.ids], labels).astype(np.int16)


def score_set(name, maps, model, config, classes, *, paint=None):
    """Build every map, print per-map lines, return (mean final rate, pooled confusion)."""
    from PIL import Image

    from topomap.evaluate import label_rates
    from topomap.pipeline import build

    print(f"\n## {name}")
    table = RateTable(classes, name_width=22, stages=("raw", "relax", "corr"),
                      suffix="   s  region oracle %")
    for map_name, grid, truth in maps:
        t = time.perf_counter()
        r = build(grid, model, config)
        sec = time.perf_counter() - t
        corrected = getattr(r, "corrected_labels", r.labels)
        oracle = label_rates(region_oracle(r.regions, r.labels, truth, classes), truth, n_classes=len(classes)).rate
        table.add(map_name, r.labels, truth, stages=(r.raw_labels, r.relaxed_labels, corrected),
                  suffix=f"   {sec:5.1f}  {100 * oracle:6.1f}")
        if paint is not None:
            paint.mkdir(parents=True, exist_ok=True)
            Image.fromarray(paint_errors(r.labels, truth)).save(paint / f"{name}__{map_name}.png")
    return table.summary()


def main(argv: list[str] | None = None) -> None:
    from topomap.config import load_config
    from topomap.legend import load_legend
    from topomap.model import load_model

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=None, help="model file (default: the shipped default model)")
    ap.add_argument("--sets", default="plans,painted", help="comma-separated: plans, painted")
    ap.add_argument("--set", action="append", default=[], help="a setting, SECTION.KEY=VALUE")
    ap.add_argument("--paint", type=Path, default=None, help="folder for error pictures")
    args = ap.parse_args(argv)
    model = load_model(args.model)
    config = load_config(None, args.set)
    classes = list(load_legend(IPA_LEGEND).classes)
    if tuple(model.classes) != tuple(classes):
        raise SystemExit(f"model classes {model.classes} differ from the benchmark legend's {classes}")
    print(f"# per-cell rate after the whole pipeline, model {args.model or 'default'}; {load()}")
    t0 = time.perf_counter()
    for name in args.sets.split(","):
        if name not in SETS:
            raise SystemExit(f"unknown set {name!r}, expected {', '.join(SETS)}")
        score_set(name, SETS[name](), model, config, classes, paint=args.paint)
    print(f"# {time.perf_counter() - t0:.0f} s; {load()}")


if __name__ == "__main__":
    main()
