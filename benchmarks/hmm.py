"""HMM place filtering along random trajectories through the seven labelled maps.

For each map of ``../shared/data/ipa/labeled/``: a model that has not seen the map (its
leave-one-map-out model from ``--models DIR/<map>.json``, as written by
``benchmarks/loo.py --save-models DIR``, or trained here on the other six), random walks of
``--length-m`` metres (20-50 cm steps) through the map's free space, scans simulated at the
poses, the raw per-pose rate and the rate after the HMM filter (DESIGN §9). Issue target:
the filter raises the per-pose rate by ≥ 5 points on average (the paper: +5.0).

    python benchmarks/hmm.py [--models DIR] [--length-m 200] [--walks 3]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import IPA_LEGEND, LABELED, load  # noqa: E402


def walk_rates(m, model, config, *, length_m: float, seed: int):
    from topomap.features import compute_features
    from topomap.grid import FREE, OCCUPIED, grid_from_state
    from topomap.hmm import actions_from_poses, forward_filter, random_trajectory
    from topomap.raycast import cast_scans

    grid = grid_from_state(np.where(m.free, FREE, OCCUPIED).astype(np.uint8), resolution=m.resolution)
    xy = random_trajectory(m.free, resolution=m.resolution, to_world=grid.cell_to_world, length_m=length_m,
                           rng=np.random.default_rng(seed))
    rows, cols = grid.world_to_cell(xy[:, 0], xy[:, 1])
    ranges = cast_scans(~m.free, rows, cols, resolution=m.resolution, n_beams=config.scan.n_beams,
                        max_range=config.scan.max_range_m)
    z = model.histogram(compute_features(ranges, spec=model.features))
    moved = actions_from_poses(xy, stay_below_m=config.hmm.stay_below_m)
    bel = forward_filter(z, moved, zbar=model.zbar, move=model.move, stay=model.stay)
    truth = m.labels[rows, cols]
    return np.mean(np.argmax(z, axis=1) == truth), np.mean(np.argmax(bel, axis=1) == truth), len(xy)


def main() -> None:
    from topomap.config import load_config
    from topomap.legend import load_legend
    from topomap.model import load_model
    from topomap.training import read_labelled_map, train_model

    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default=None, help="folder of leave-one-out models <map>.json")
    ap.add_argument("--length-m", type=float, default=200.0)
    ap.add_argument("--walks", type=int, default=3, help="random walks per map")
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    config = load_config(None, args.set)
    legend = load_legend(IPA_LEGEND)
    maps = [read_labelled_map(p, legend) for p in sorted(LABELED.glob("*.png"))]
    print(f"# HMM along random trajectories of {args.length_m:g} m, {args.walks} per map, {load()}")
    print(f"{'map':28s} {'poses':>6s} {'raw %':>7s} {'HMM %':>7s} {'gain':>6s}")
    gains, raws, filts = [], [], []
    for i, m in enumerate(maps):
        path = Path(args.models) / f"{m.name}.json" if args.models else None
        if path is not None and path.exists():
            model = load_model(path)
        else:
            model, _ = train_model([x for j, x in enumerate(maps) if j != i], legend, config)
        res = [walk_rates(m, model, config, length_m=args.length_m, seed=1000 * i + w) for w in range(args.walks)]
        n = sum(r[2] for r in res)
        raw = sum(r[0] * r[2] for r in res) / n
        filt = sum(r[1] * r[2] for r in res) / n
        raws.append(raw)
        filts.append(filt)
        gains.append(filt - raw)
        print(f"{m.name:28s} {n:6d} {100 * raw:7.2f} {100 * filt:7.2f} {100 * (filt - raw):+6.2f}", flush=True)
    print(f"{'mean':28s} {'':6s} {100 * np.mean(raws):7.2f} {100 * np.mean(filts):7.2f} {100 * np.mean(gains):+6.2f}")
    print(f"# {load()}")


if __name__ == "__main__":
    main()
