"""Room-segmentation benchmark on the 12 buildings of ``../shared/data/ipa/maps/``.

Builds every map, plain and furnished, with the default model (or ``--model``), scores the
regions against ``NAME_gt_segmentation.png`` with the benchmark's recall / precision
(``../shared/data/ipa/README.md``) and with the field's other metrics (MAORIS's per-room
Matthews correlation coefficient, ROSE²'s best-match IoU over rooms and over segments), prints the
table with the peer methods' figures next to ours and the time per map; then the per-cell rate on the seven labelled maps before
relaxation, after relaxation and after correction. Segments are the graph's nodes with doors
as edges (``build --doors-as-edges --segments``): each doorway cell belongs to the nearest
room or corridor it joins, as in the benchmark's ground truth.

    python benchmarks/segmentation.py [--model M] [--maps a,b] [--skip-labelled]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import IPA_LEGEND, LABELED, MAPS, ipa_yaml, load  # noqa: E402

PEERS = [  # recall / precision, plain | furnished, on all 20 buildings
    # re-measured with each peer's own code (README of the data)
    ("morphological", 98.1, 88.5, 84.6, 90.5, "0.35 s"),
    ("distance", 96.9, 88.4, 76.1, 88.4, "0.5 s"),
    ("Voronoi", 94.9, 94.9, 87.0, 94.4, "10 s"),
    ("AdaBoost (re-measured)", 91.7, 90.2, 85.4, 88.1, "~100 s"),
    # as published (Bormann et al., ICRA 2016)
    ("AdaBoost (published)", 89.2, 90.4, 85.1, 87.1, "-"),
]


def building_names() -> list[str]:
    return sorted(p.name[: -len("_gt_segmentation.png")] for p in MAPS.glob("*_gt_segmentation.png"))


def furnished_image(name: str) -> Path:
    return MAPS / f"{name}_furnitures.png"


def score_map(image: Path, gt: Path, model, config, folder: Path):
    from PIL import Image

    from topomap.evaluate import segmentation_scores
    from topomap.grid import load_map
    from topomap.pipeline import build

    t = time.perf_counter()
    grid = load_map(ipa_yaml(image, folder))
    result = build(grid, model, config, doors_as_edges=True)
    seconds = time.perf_counter() - t
    gt_grey = np.asarray(Image.open(gt).convert("L"))
    score = segmentation_scores(result.segments, gt_grey)
    return score, seconds, result


def nodes_on_own_segment(result) -> tuple[int, int]:
    """(nodes whose x, y falls on a free cell of their own segment, nodes); the map frame is
    the benchmark's (0.05 m, origin 0, yaw 0)."""
    H, W = result.segments.shape
    ok = 0
    for n, d in result.graph.nodes(data=True):
        r = int(np.floor(H - d["y"] / 0.05))
        c = int(np.floor(d["x"] / 0.05))
        ok += bool(0 <= r < H and 0 <= c < W and result.segments[r, c] == n)
    return ok, result.graph.number_of_nodes()


def labelled_rates(model, config):
    """Per-cell rates on the labelled maps: raw, after relaxation, after correction (and geometric
    doors), final (after the region classes); per-class recall and the confusion matrix."""
    from topomap.evaluate import label_rates
    from topomap.grid import FREE, OCCUPIED, grid_from_state
    from topomap.legend import load_legend
    from topomap.pipeline import build
    from topomap.training import read_labelled_map

    legend = load_legend(IPA_LEGEND)
    rows = []
    total = None
    for p in sorted(LABELED.glob("*.png")):
        m = read_labelled_map(p, legend)
        state = np.where(m.free, FREE, OCCUPIED).astype(np.uint8)
        grid = grid_from_state(state, resolution=m.resolution, source=str(p))
        r = build(grid, model, config)
        k = len(legend.classes)
        stages = (r.raw_labels, r.relaxed_labels, r.corrected_labels, r.labels)
        rates = [label_rates(x, m.labels, n_classes=k).rate for x in stages]
        final = label_rates(r.labels, m.labels, n_classes=k)
        total = final.confusion if total is None else total + final.confusion
        rows.append((m.name, *rates))
        print(f"{m.name:28s} {100 * rates[0]:7.2f} {100 * rates[1]:9.2f} {100 * rates[2]:10.2f} {100 * rates[3]:7.2f} "
              + " ".join(f"{100 * v:8.1f}" for v in final.recall), flush=True)
    mean = np.mean([r[1:] for r in rows], axis=0)
    print(f"{'mean':28s} {100 * mean[0]:7.2f} {100 * mean[1]:9.2f} {100 * mean[2]:10.2f} {100 * mean[3]:7.2f}")
    print("final labels, confusion summed over the maps (rows truth, columns predicted):", ", ".join(legend.classes))
    for c, row in zip(legend.classes, total):
        print(f"  {c:10s} " + " ".join(f"{v:9d}" for v in row)
              + f"   recall {100 * row[legend.classes.index(c)] / max(row.sum(), 1):.1f} %")


def main() -> None:
    from topomap.config import load_config
    from topomap.model import load_model

    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default=None)
    ap.add_argument("--maps", default=None, help="comma-separated building names (default: all 12)")
    ap.add_argument("--skip-labelled", action="store_true")
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    model = load_model(args.model)
    config = load_config(None, args.set)
    names = args.maps.split(",") if args.maps else building_names()
    print(f"# segmentation benchmark, model {args.model or 'default'}, {load()}")
    print(f"{'map':24s} {'plain R':>8s} {'P':>6s} {'s':>6s} {'furn R':>8s} {'P':>6s} {'s':>6s} {'segs':>5s} {'rooms':>5s}"
          f" | {'MCC':>6s} {'IoU r':>6s} {'IoU s':>6s} {'fMCC':>6s} {'IoU r':>6s} {'IoU s':>6s}")
    plain, furn, times, extra = [], [], [], []
    on_region = np.zeros(2, int)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name in names:
            gt = MAPS / f"{name}_gt_segmentation.png"
            a, ta, ra = score_map(MAPS / f"{name}.png", gt, model, config, folder)
            b, tb, rb = score_map(furnished_image(name), gt, model, config, folder)
            on_region += np.add(nodes_on_own_segment(ra), nodes_on_own_segment(rb))
            plain.append((a.recall, a.precision))
            furn.append((b.recall, b.precision))
            times += [ta, tb]
            extra.append((a.mcc, a.room_iou, a.segment_iou, b.mcc, b.room_iou, b.segment_iou))
            print(f"{name:24s} {a.recall:8.1f} {a.precision:6.1f} {ta:6.2f} {b.recall:8.1f} {b.precision:6.1f} "
                  f"{tb:6.2f} {a.n_segments:5d} {a.n_rooms:5d} | {a.mcc:6.3f} {a.room_iou:6.1f} {a.segment_iou:6.1f} "
                  f"{b.mcc:6.3f} {b.room_iou:6.1f} {b.segment_iou:6.1f}", flush=True)
    pm, fm = np.mean(plain, axis=0), np.mean(furn, axis=0)
    em = np.mean(extra, axis=0)
    print(f"{'topomap (mean)':24s} {pm[0]:8.2f} {pm[1]:6.2f} {'':6s} {fm[0]:8.2f} {fm[1]:6.2f}   "
          f"{np.mean(times):.2f} s per map (median {np.median(times):.2f}, max {np.max(times):.2f})")
    print(f"{'topomap (mean)':24s} plain MCC {em[0]:.3f}, best-match IoU rooms {em[1]:.1f} / segments {em[2]:.1f}; "
          f"furnished MCC {em[3]:.3f}, IoU {em[4]:.1f} / {em[5]:.1f}")
    print(f"# nodes whose x, y lies on a free cell of their own segment: {on_region[0]} of {on_region[1]}")
    print("# peers (all 20 buildings; ours: the 12 shared ones); MCC and IoU are not known for them")
    for name, pr, pp, fr, fp, t in PEERS:
        print(f"{name:24s} {pr:8.1f} {pp:6.1f} {'':6s} {fr:8.1f} {fp:6.1f}   {t} per map")
    if not args.skip_labelled:
        print("\n# per-cell rate on the labelled maps (%): raw, after relaxation, after correction (+ doors),"
              " final (+ region classes); final recall per class")
        print(f"{'map':28s} {'raw':>7s} {'relaxed':>9s} {'corrected':>10s} {'final':>7s} "
              + " ".join(f"{c[:8]:>8s}" for c in ("room", "corridor", "doorway")))
        labelled_rates(model, config)
    print(f"# {load()}")


if __name__ == "__main__":
    main()
