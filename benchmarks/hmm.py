"""HMM place filtering along random trajectories through the seven labelled maps.

For each map of ``../shared/data/ipa/labeled/``: a model that has not seen the map (its
leave-one-map-out model from ``--models DIR/<map>.json``, as written by
``benchmarks/loo.py --save-models DIR``, or trained here on the other six; or ``--model``, one
model for all, e.g. ``default``, trained on synthetic buildings only), random walks of
``--length-m`` metres (20-50 cm steps) through the map's free space, scans simulated at the
poses, the raw per-pose rate and the rate after the HMM filter (DESIGN §9). Issue target:
the filter raises the per-pose rate by ≥ 5 points on average (the paper: +5.0).

Also the structure of the raw errors along the walks (issue #7): the mean length of a run of
consecutive wrong poses, the share of the errors in runs longer than 5 and 20 poses (at
20-50 cm steps: > ~1.75 m and > ~7 m, too long for a filter whose Move matrix keeps a room
for ~70 steps to fix without also delaying every true class change), and two ceilings: the
rate of an oracle that fixes every error run shorter than 5 poses, and the rate of the same
forward filter with "oracle" statistics taken from the test map's own truth (transitions
counted along the walks, P(z | l) = the test confusion of argmax z) — no trained model can
know them.

    python benchmarks/hmm.py [--models DIR | --model default|M] [--length-m 200] [--walks 10]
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
    return z, bel, truth


def error_runs(wrong: np.ndarray) -> np.ndarray:
    """Lengths of the runs of consecutive True entries of a (T,) bool array."""
    w = np.concatenate([[False], np.asarray(wrong, dtype=bool), [False]]).astype(np.int8)
    d = np.diff(w)
    return np.flatnonzero(d == -1) - np.flatnonzero(d == 1)


def oracle_hmm_rate(walks, n_classes: int) -> float:
    """Per-pose rate of the forward filter with statistics from the test map's truth itself.

    Transitions: label changes counted along the walks; P(z | l): the confusion of argmax z
    (add-one smoothed). A reference ceiling, not reachable by a model trained elsewhere.
    """
    from topomap.hmm import filter_likelihoods

    K = n_classes
    A = np.ones((K, K))
    E = np.ones((K, K))
    for z, _bel, truth in walks:
        np.add.at(A, (truth[:-1], truth[1:]), 1)
        np.add.at(E, (truth, np.argmax(z, axis=1)), 1)
    A /= A.sum(axis=1, keepdims=True)
    E /= E.sum(axis=1, keepdims=True)
    right = n = 0
    for z, _bel, truth in walks:
        lik = E[:, np.argmax(z, axis=1)].T  # eq. (1.3) with P(z | l) = E[l, argmax z]
        bel = filter_likelihoods(lik, np.ones(len(lik), dtype=bool), move=A, stay=A)
        right += int(np.sum(np.argmax(bel, axis=1) == truth))
        n += len(lik)
    return right / n


def main() -> None:
    from topomap.config import load_config
    from topomap.legend import load_legend
    from topomap.model import load_model
    from topomap.training import read_labelled_map, train_model

    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default=None, help="folder of leave-one-out models <map>.json")
    ap.add_argument("--model", default=None,
                    help="one model for every map, e.g. default (the shipped one, which has seen no real map)")
    ap.add_argument("--length-m", type=float, default=200.0)
    ap.add_argument("--walks", type=int, default=10, help="random walks per map")
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    config = load_config(None, args.set)
    legend = load_legend(IPA_LEGEND)
    maps = [read_labelled_map(p, legend) for p in sorted(LABELED.glob("*.png"))]
    print(f"# HMM along random trajectories of {args.length_m:g} m, {args.walks} per map, {load()}")
    print(f"{'map':28s} {'poses':>6s} {'raw %':>7s} {'HMM %':>7s} {'gain':>6s} | {'run':>4s} {'>5':>4s} "
          f"{'>20':>4s} | {'fix<5':>6s} {'orHMM':>6s}")
    gains, raws, filts, fix5s, orhs = [], [], [], [], []
    for i, m in enumerate(maps):
        path = Path(args.models) / f"{m.name}.json" if args.models else None
        if args.model is not None:
            model = load_model(None if args.model == "default" else args.model)
        elif path is not None and path.exists():
            model = load_model(path)
        else:
            model, _ = train_model([x for j, x in enumerate(maps) if j != i], legend, config)
        res = [walk_rates(m, model, config, length_m=args.length_m, seed=1000 * i + w) for w in range(args.walks)]
        n = sum(len(t) for _z, _b, t in res)
        wrong = [np.argmax(z, axis=1) != t for z, _b, t in res]
        raw = 1.0 - sum(int(w.sum()) for w in wrong) / n
        filt = sum(int(np.sum(np.argmax(b, axis=1) == t)) for _z, b, t in res) / n
        runs = np.concatenate([error_runs(w) for w in wrong])
        err = max(int(runs.sum()), 1)
        fix5 = raw + runs[runs < 5].sum() / n
        orh = oracle_hmm_rate(res, len(model.classes))
        raws.append(raw)
        filts.append(filt)
        gains.append(filt - raw)
        fix5s.append(fix5)
        orhs.append(orh)
        print(f"{m.name:28s} {n:6d} {100 * raw:7.2f} {100 * filt:7.2f} {100 * (filt - raw):+6.2f} | "
              f"{runs.mean() if len(runs) else 0:4.1f} {100 * runs[runs > 5].sum() / err:3.0f}% "
              f"{100 * runs[runs > 20].sum() / err:3.0f}% | {100 * fix5:6.2f} {100 * orh:6.2f}", flush=True)
    print(f"{'mean':28s} {'':6s} {100 * np.mean(raws):7.2f} {100 * np.mean(filts):7.2f} {100 * np.mean(gains):+6.2f} | "
          f"{'':14s} | {100 * np.mean(fix5s):6.2f} {100 * np.mean(orhs):6.2f}")
    print("# run: mean length of an error run (poses); >5, >20: share of the raw errors in runs longer than "
          "5 / 20 poses; fix<5: oracle fixing every run < 5 poses; orHMM: the filter with the test map's own "
          "transitions and confusion (ceilings from the test truth, not reachable)")
    print(f"# {load()}")


if __name__ == "__main__":
    main()
