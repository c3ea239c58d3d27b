"""The HMM along trajectories: random walks, the real Freiburg 079 log, and the paper's Figure 1.11.

Three measurements (DESIGN §9, issue 15 part 5):

``walks`` (default): for each of the seven labelled maps of ``../shared/data/ipa/labeled/``, a
model that has not seen the map (``--models DIR/<map>.json`` from ``benchmarks/loo.py
--save-models DIR``, or trained here on the other six; or ``--model``, one model for all, e.g.
``default``, trained on synthetic buildings only), ``--walks`` random walks of ``--length-m``
metres with steps of ``--step-min-m``…``--step-max-m`` (default 0.5-1.5 m: real robots' poses
are about 1 m apart; 0.05-0.2 m is a 4 Hz log like Freiburg 079's), scans of the model's sensor
simulated at the poses (a front laser faces the direction of travel). Per map: the raw per-pose rate, the rate after the HMM with the default settings and after
the paper's causal filter (``hmm.lag_m=0``), and the structure of the raw errors along the walks:
the mean length of a run of consecutive wrong poses, the share of the errors in runs longer than
5 and 20 poses, and two ceilings: an oracle that fixes every error run shorter than 5 poses, and
the same forward filter with "oracle" statistics from the test map's own truth (transitions
counted along the walks, P(z | l) = the test confusion of argmax z) — no trained model can know
them.

``log``: the 4791 poses of ``../shared/data/logs/freiburg-079-in-map.clf.gz`` in
``Freiburg79_scan.yaml``, through the real ``topomap track`` command: (a) the recorded scans
(the log itself) and (b) 360° scans cast in the map at the logged poses (a pose CSV of the poses
on free cells; the ceiling case). Truth per pose from ``Freiburg79_scan_gt_segmentation.png``:
its 8-connected free components (> 100 px) are the rooms, except the elongated ones (longer side
> 4 × the shorter), which are the central corridor (it is drawn in two halves); a pose within
``--door-m`` (0.5 m: the labelled maps paint ~1 m squares across each door) of a closing line
that touches a room is a doorway. Reported with doorways and without (every pose room or
corridor by its component; a doorway answer is then wrong).

``strength`` (the paper's Figure 1.11): the HMM's gain as a function of classifier strength.
Each binary classifier of the model keeps only its first 5 %…100 % of weak classifiers; z̄(l)
and the evidence weights β(d), which depend on the classifier, are learned again for each
truncated model on ``--train-maps`` (synthetic buildings; ``make model`` makes them) — never on
the test maps. Walks as in ``walks`` on the seven labelled maps. The paper: +5.0 points on
average.

    python benchmarks/hmm.py [walks] [--models DIR | --model default|M] [--length-m 200] [--walks 10]
                             [--step-min-m 0.5 --step-max-m 1.5] [--realism exact|model] [--set KEY=VALUE]
    python benchmarks/hmm.py log [--model M] [--door-m 0.5]
    python benchmarks/hmm.py strength [--model default] [--fractions 5,10,25,50,100]
                                      [--train-maps 'build/train/*_labels.png'] [--n-train 24]
"""

from __future__ import annotations

import argparse
import glob
import gzip
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import IPA_LEGEND, LABELED, MAPS, ROOT, load  # noqa: E402

LOGS = ROOT.parent / "shared" / "data" / "logs"
F79_LOG = LOGS / "freiburg-079-in-map.clf.gz"
F79_YAML = LOGS / "Freiburg79_scan.yaml"
F79_SEG = MAPS / "Freiburg79_scan_gt_segmentation.png"
F79_MAP = MAPS / "Freiburg79_scan.png"


# --------------------------------------------------------------------------- walks


def walk_rates(m, model, config, *, length_m: float, seed: int, step_min_m: float, step_max_m: float,
               realism: str = "exact"):
    """One random walk in labelled map ``m``: z, Bel (default settings), Bel (lag 0), truth.
    ``realism="model"``: the scans get the noise, dropouts and short returns the model was
    trained with (its sensor's realism; dropouts read as ``track`` reads them), else exact."""
    import dataclasses

    from topomap.features import compute_features
    from topomap.grid import FREE, OCCUPIED, grid_from_state
    from topomap.hmm import random_trajectory
    from topomap.training import trajectory_scans

    grid = grid_from_state(np.where(m.free, FREE, OCCUPIED).astype(np.uint8), resolution=m.resolution)
    xy = random_trajectory(m.free, resolution=m.resolution, to_world=grid.cell_to_world, length_m=length_m,
                           step_min_m=step_min_m, step_max_m=step_max_m, rng=np.random.default_rng(seed))
    rows, cols = grid.world_to_cell(xy[:, 0], xy[:, 1])
    # the model's own sensor, facing the direction of travel; exact ranges or the model's realism
    rng = np.random.default_rng([seed, 15]) if realism == "model" else None
    scans = trajectory_scans(m.free, rows, cols, xy, resolution=m.resolution, sensor=model.sensor, rng=rng,
                             no_return=config.track.no_return)
    z = model.histogram(compute_features(scans, spec=model.features))
    bel = model.hmm_belief(z, xy, config.hmm)
    bel0 = model.hmm_belief(z, xy, dataclasses.replace(config.hmm, lag_m=0.0))
    return z, bel, bel0, m.labels[rows, cols]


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
    for z, *_bels, truth in walks:
        np.add.at(A, (truth[:-1], truth[1:]), 1)
        np.add.at(E, (truth, np.argmax(z, axis=1)), 1)
    A /= A.sum(axis=1, keepdims=True)
    E /= E.sum(axis=1, keepdims=True)
    right = n = 0
    for z, *_bels, truth in walks:
        lik = E[:, np.argmax(z, axis=1)].T  # eq. (1.3) with P(z | l) = E[l, argmax z]
        bel = filter_likelihoods(lik, np.ones(len(lik), dtype=bool), move=A, stay=A)
        right += int(np.sum(np.argmax(bel, axis=1) == truth))
        n += len(lik)
    return right / n


def _models_for(maps, args, config, legend):
    from topomap.model import load_model
    from topomap.training import train_model

    for i, m in enumerate(maps):
        path = Path(args.models) / f"{m.name}.json" if args.models else None
        if args.model is not None:
            yield load_model(None if args.model == "default" else args.model)
        elif path is not None and path.exists():
            yield load_model(path)
        else:
            yield train_model([x for j, x in enumerate(maps) if j != i], legend, config)[0]


def run_walks(args, config) -> None:
    from topomap.legend import load_legend
    from topomap.training import read_labelled_map

    legend = load_legend(IPA_LEGEND)
    maps = [read_labelled_map(p, legend) for p in sorted(LABELED.glob("*.png"))]
    print(f"# HMM along random walks of {args.length_m:g} m with {args.step_min_m:g}-{args.step_max_m:g} m steps, "
          f"{args.walks} per map; scans {args.realism}; hmm.lag_m={config.hmm.lag_m:g}; {load()}")
    print(f"{'map':28s} {'poses':>6s} {'raw %':>7s} {'HMM %':>7s} {'gain':>6s} {'lag0 %':>7s} | {'run':>4s} "
          f"{'>5':>4s} {'>20':>4s} | {'fix<5':>6s} {'orHMM':>6s}")
    cols = {k: [] for k in ("raw", "hmm", "hmm0", "fix5", "orh")}
    for i, (m, model) in enumerate(zip(maps, _models_for(maps, args, config, legend))):
        res = [walk_rates(m, model, config, length_m=args.length_m, seed=1000 * i + w, step_min_m=args.step_min_m,
                          step_max_m=args.step_max_m, realism=args.realism) for w in range(args.walks)]
        n = sum(len(t) for *_r, t in res)
        wrong = [np.argmax(z, axis=1) != t for z, _b, _b0, t in res]
        raw = 1.0 - sum(int(w.sum()) for w in wrong) / n
        hmm = sum(int(np.sum(np.argmax(b, axis=1) == t)) for _z, b, _b0, t in res) / n
        hmm0 = sum(int(np.sum(np.argmax(b0, axis=1) == t)) for _z, _b, b0, t in res) / n
        runs = np.concatenate([error_runs(w) for w in wrong])
        err = max(int(runs.sum()), 1)
        fix5 = raw + runs[runs < 5].sum() / n
        orh = oracle_hmm_rate(res, len(model.classes))
        for k, v in zip(cols, (raw, hmm, hmm0, fix5, orh)):
            cols[k].append(v)
        print(f"{m.name:28s} {n:6d} {100 * raw:7.2f} {100 * hmm:7.2f} {100 * (hmm - raw):+6.2f} {100 * hmm0:7.2f} | "
              f"{runs.mean() if len(runs) else 0:4.1f} {100 * runs[runs > 5].sum() / err:3.0f}% "
              f"{100 * runs[runs > 20].sum() / err:3.0f}% | {100 * fix5:6.2f} {100 * orh:6.2f}", flush=True)
    mean = {k: 100 * np.mean(v) for k, v in cols.items()}
    worst = 100 * min(h - r for h, r in zip(cols["hmm"], cols["raw"]))
    print(f"{'mean':28s} {'':6s} {mean['raw']:7.2f} {mean['hmm']:7.2f} {mean['hmm'] - mean['raw']:+6.2f} "
          f"{mean['hmm0']:7.2f} | {'':14s} | {mean['fix5']:6.2f} {mean['orh']:6.2f}")
    print(f"# worst per-map change with the HMM: {worst:+.2f} points")
    print("# lag0: the paper's causal filter (hmm.lag_m=0); run: mean length of an error run (poses); >5, >20: "
          "share of the raw errors in runs longer than 5 / 20 poses; fix<5: oracle fixing every run < 5 poses; "
          "orHMM: the filter with the test map's own transitions and confusion (ceilings from the test truth)")
    print(f"# {load()}")


# --------------------------------------------------------------------------- the Freiburg 079 log


def freiburg_truth(classes, *, door_m: float = 0.5, resolution: float = 0.059452):
    """Per-cell truth (H, W) int of Freiburg 079 in class indices, −1 = none: with doorways and without."""
    from PIL import Image
    from scipy import ndimage as ndi

    seg = np.asarray(Image.open(F79_SEG).convert("L"))
    plan = np.asarray(Image.open(F79_MAP).convert("L")) >= 250
    free = seg >= 250
    lab, n = ndi.label(free, structure=np.ones((3, 3)))
    sizes = np.bincount(lab.ravel(), minlength=n + 1)
    room = np.zeros(seg.shape, bool)
    corridor = np.zeros(seg.shape, bool)
    for i, sl in enumerate(ndi.find_objects(lab), start=1):
        if sl is None or sizes[i] <= 100:
            continue
        h, w = sl[0].stop - sl[0].start, sl[1].stop - sl[1].start
        (corridor if max(h, w) > 4 * min(h, w) else room)[lab == i] = True
    lines = plan & ~free
    door_px = lines & ndi.binary_dilation(room, iterations=2)  # the corridor's own split is no door
    door = plan & (ndi.distance_transform_edt(~door_px) * resolution <= door_m)
    nodoor = np.full(seg.shape, -1)
    nodoor[room] = classes.index("room")
    nodoor[corridor] = classes.index("corridor")
    withdoor = nodoor.copy()
    withdoor[door & (nodoor >= 0)] = classes.index("doorway")
    return withdoor, nodoor


def _track(args_list, out: Path) -> tuple[list[list[str]], float, float]:
    """Run ``topomap track``; its CSV rows (without header), wall and CPU seconds (children)."""
    exe = shutil.which("topomap", path=str(Path(sys.executable).parent)) or "topomap"
    t0, c0 = time.perf_counter(), os.times()
    subprocess.run([exe, "track", *args_list, "-o", str(out), "--overwrite", "-q"], check=True)
    t1, c1 = time.perf_counter(), os.times()
    rows = [line.split(",") for line in out.read_text().splitlines()[1:]]
    return rows, t1 - t0, (c1.children_user - c0.children_user) + (c1.children_system - c0.children_system)


def run_log(args, config) -> None:
    from topomap.grid import load_map
    from topomap.model import load_model

    model = load_model(None if args.model in (None, "default") else args.model)
    classes = model.classes
    grid = load_map(F79_YAML)
    withdoor, nodoor = freiburg_truth(classes, door_m=args.door_m, resolution=grid.resolution)
    extra = [] if args.model in (None, "default") else ["--model", args.model]
    for s in args.set:
        extra += ["--set", s]
    print(f"# Freiburg 079 log through topomap track ({F79_LOG.name}, {F79_YAML.name}); {load()}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        log = tmp / "f79.clf"
        log.write_bytes(gzip.decompress(F79_LOG.read_bytes()))
        xy, theta = [], []
        for line in log.read_text().splitlines():
            tok = line.split()
            if tok and tok[0] == "FLASER":
                n = int(tok[1])
                xy.append((float(tok[2 + n]), float(tok[3 + n])))
                theta.append(float(tok[4 + n]))
        xy = np.array(xy)
        rows, cols = grid.world_to_cell(xy[:, 0], xy[:, 1])
        inside = grid.contains(rows, cols)
        on_free = inside.copy()
        on_free[inside] = grid.free[rows[inside], cols[inside]]
        poses = tmp / "poses.csv"
        poses.write_text("x,y,theta\n" + "".join(f"{float(x)!r},{float(y)!r},{float(np.degrees(t))!r}\n"
                                                 for (x, y), t in zip(xy[on_free], np.asarray(theta)[on_free])))
        steps = np.hypot(*np.diff(xy, axis=0).T)
        print(f"# {len(xy)} poses ({on_free.sum()} on free cells); steps median {np.median(steps):.3f} m, "
              f"5-95 % {np.percentile(steps, 5):.3f}-{np.percentile(steps, 95):.3f} m, "
              f"{np.mean(steps < config.hmm.stay_below_m) * 100:.0f} % shorter than hmm.stay_below_m")
        print(f"{'scans':24s} {'truth':9s} {'poses':>6s} {'raw %':>7s} {'HMM %':>7s} {'gain':>6s} {'lag0 %':>7s} "
              f"{'gain0':>6s} | {'wall s':>6s} {'cpu s':>6s}")
        for name, src, sel in (("recorded (the log)", log, np.ones(len(xy), bool)),
                               ("360° cast at the poses", poses, on_free)):
            out, wall, cpu = _track([str(F79_YAML), str(src), *extra], tmp / "out.csv")
            out0, _w, _c = _track([str(F79_YAML), str(src), *extra, "--set", "hmm.lag_m=0"], tmp / "out0.csv")
            r, c = rows[sel], cols[sel]
            ok_in = inside[sel]
            for tname, truth_map in (("doorways", withdoor), ("none", nodoor)):
                t = np.full(len(r), -1)
                t[ok_in] = truth_map[r[ok_in], c[ok_in]]
                ok = t >= 0
                lab = {k: np.array([classes.index(row[i]) for row in o]) for k, (o, i) in
                       {"raw": (out, 2), "hmm": (out, 3), "hmm0": (out0, 3)}.items()}
                rate = {k: 100 * np.mean(v[ok] == t[ok]) for k, v in lab.items()}
                print(f"{name:24s} {tname:9s} {ok.sum():6d} {rate['raw']:7.2f} {rate['hmm']:7.2f} "
                      f"{rate['hmm'] - rate['raw']:+6.2f} {rate['hmm0']:7.2f} {rate['hmm0'] - rate['raw']:+6.2f} | "
                      f"{wall:6.2f} {cpu:6.2f}", flush=True)
    print("# truth 'doorways': poses within --door-m of a door line are doorway; 'none': every pose room or "
          "corridor by its segment. lag0: the paper's causal filter (hmm.lag_m=0). wall/cpu: the whole "
          "track command (user+sys)")
    print(f"# {load()}")


# --------------------------------------------------------------------------- Figure 1.11


def truncated(dl, fraction: float):
    """The decision list with each binary classifier cut to its first ceil(fraction·T) weak classifiers."""
    import dataclasses
    import math

    from topomap.boosting import BinaryBoost

    def cut(b):
        n = max(1, math.ceil(fraction * b.n_weak))
        return BinaryBoost(b.feature[:n], b.kind[:n], b.polarity[:n], b.theta1[:n], b.theta2[:n], b.alpha[:n])

    return dataclasses.replace(dl, boosts=tuple(cut(b) for b in dl.boosts))


def run_strength(args, config) -> None:
    from topomap.legend import load_legend
    from topomap.model import load_model
    from topomap.training import read_labelled_map, refit_hmm

    base = load_model(None if args.model in (None, "default") else args.model)
    train_paths = sorted(glob.glob(args.train_maps))[: args.n_train]
    if not train_paths:
        sys.exit(f"no training maps match {args.train_maps!r}; run `make model` (or pass --train-maps)")
    train = [read_labelled_map(p, load_legend(None)) for p in train_paths]
    legend = load_legend(IPA_LEGEND)
    maps = [read_labelled_map(p, legend) for p in sorted(LABELED.glob("*.png"))]
    fractions = [float(f) / 100 for f in args.fractions.split(",")]
    print(f"# Figure 1.11: HMM gain by classifier strength; walks of {args.length_m:g} m with "
          f"{args.step_min_m:g}-{args.step_max_m:g} m steps, {args.walks} per map on the {len(maps)} labelled maps; "
          f"z̄ and β(d) re-learned per model on {len(train)} training maps; {load()}")
    print(f"{'weak %':>6s} {'T':>9s} {'raw %':>7s} {'HMM %':>7s} {'gain':>6s} {'lag0 %':>7s} {'gain0':>6s} "
          f"{'worst':>6s}  beta(d)")
    gains, gains0 = [], []
    for f in fractions:
        model = refit_hmm(base, train, config, decision_list=truncated(base.decision_list, f))
        raws, hmms, hmm0s = [], [], []
        for i, m in enumerate(maps):
            res = [walk_rates(m, model, config, length_m=args.length_m, seed=1000 * i + w,
                              step_min_m=args.step_min_m, step_max_m=args.step_max_m) for w in range(args.walks)]
            n = sum(len(t) for *_r, t in res)
            raws.append(sum(int(np.sum(np.argmax(z, axis=1) == t)) for z, _b, _b0, t in res) / n)
            hmms.append(sum(int(np.sum(np.argmax(b, axis=1) == t)) for _z, b, _b0, t in res) / n)
            hmm0s.append(sum(int(np.sum(np.argmax(b0, axis=1) == t)) for _z, _b, b0, t in res) / n)
        raw, hmm, hmm0 = (100 * np.mean(v) for v in (raws, hmms, hmm0s))
        gains.append(hmm - raw)
        gains0.append(hmm0 - raw)
        worst = 100 * min(h - r for h, r in zip(hmms, raws))
        ts = "/".join(str(b.n_weak) for b in model.decision_list.boosts)
        beta = ",".join(f"{w:g}" for w in model.kl_weight.weights) if model.kl_weight is not None else "1"
        print(f"{100 * f:6.0f} {ts:>9s} {raw:7.2f} {hmm:7.2f} {hmm - raw:+6.2f} {hmm0:7.2f} {hmm0 - raw:+6.2f} "
              f"{worst:+6.2f}  {beta}", flush=True)
    print(f"# average gain over the {len(fractions)} models: {np.mean(gains):+.2f} points with the default settings, "
          f"{np.mean(gains0):+.2f} with the causal filter (paper: +5.0); worst: the largest per-map loss")
    print(f"# {load()}")


def main() -> None:
    from topomap.config import load_config

    ap = argparse.ArgumentParser()
    ap.add_argument("what", nargs="?", default="walks", choices=("walks", "log", "strength"))
    ap.add_argument("--models", default=None, help="folder of leave-one-out models <map>.json")
    ap.add_argument("--model", default=None,
                    help="one model for every map, e.g. default (the shipped one, which has seen no real map)")
    ap.add_argument("--length-m", type=float, default=200.0)
    ap.add_argument("--walks", type=int, default=10, help="random walks per map")
    ap.add_argument("--step-min-m", type=float, default=0.5)
    ap.add_argument("--step-max-m", type=float, default=1.5)
    ap.add_argument("--realism", default="exact", choices=("exact", "model"),
                    help="walks: exact simulated ranges, or with the model's sensor realism (noise, dropouts, short returns)")
    ap.add_argument("--door-m", type=float, default=0.5, help="log: doorway truth within this of a door line")
    ap.add_argument("--fractions", default="5,10,25,50,75,100", help="strength: percentages of weak classifiers")
    ap.add_argument("--train-maps", default=str(ROOT / "build" / "train" / "*_labels.png"))
    ap.add_argument("--n-train", type=int, default=24, help="strength: training maps used to re-learn z̄ and β")
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    config = load_config(None, args.set)
    if args.what == "strength" and args.model is None:
        args.model = "default"
    {"walks": run_walks, "log": run_log, "strength": run_strength}[args.what](args, config)


if __name__ == "__main__":
    main()
