"""Per-pose place rates on the real Freiburg 079 log (180° front laser), every sensor variant.

    python benchmarks/freiburg79.py [--model-360 M] [--model-180 M] [--every N] [--set KEY=VALUE ...]

The log (``../shared/data/logs/freiburg-079-in-map.clf.gz``: 4791 FLASER scans, 360 readings
at 0.5° from −90°, poses in the frame of ``Freiburg79_scan.yaml``) has no labels; the truth
per pose comes from ``Freiburg79_scan_gt_segmentation.png``, which separates the rooms:

* a pose's segment is the 8-connected free component of the ground-truth image it lies in
  (the nearest free pixel within 0.3 m for poses on a drawn line or wall pixel; farther
  poses have no truth);
* the long central corridor is the building's only corridor: the components at least four
  times wider than high (it is drawn as two such pieces); every other component is a room;
* doorway: a pose within 0.5 m of a point where the path crosses from a room into another
  segment (the midpoint of the two poses either side). Crossings between the two corridor
  pieces are not doors.

Rates are reported over all poses with truth and over the non-doorway poses only, raw (the
classifier's argmax) and after the HMM, with the predicted class shares. Variants:

The 360° model on the recorded scans is the one ``track`` picks for them, the shipped real-laser
model (trained with range noise, dropouts and short returns), unless ``--model-360`` is given.

* ``360 + max-range fill``: the 360° model on the 180° scan with the unseen half filled with
  the maximum range (what ``track`` did before sensors were modelled);
* ``360 + complete-from-map``: the 360° model, the unseen half cast in the map from the pose;
* ``180 model``: the 180° front-laser model on the recorded beams;
* no-return readings (2.1 % of this log's beams) are interpolated from their neighbours along the
  scan (``track.no_return: interpolate``, the default) or read as the maximum range;
* ``simulated 360 / 180``: scans simulated in the map at the same poses (and headings), with
  the matching model (for exact 360° scans the default model, as ``track`` picks for a poses CSV;
  the real-laser model beside it): the ceiling without real-sensor effects.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import ROOT, load  # noqa: E402

LOGS = ROOT.parent / "shared" / "data" / "logs"
LOG = LOGS / "freiburg-079-in-map.clf.gz"
MAP_YAML = LOGS / "Freiburg79_scan.yaml"
GT = ROOT.parent / "shared" / "data" / "ipa" / "maps" / "Freiburg79_scan_gt_segmentation.png"
DOOR_RADIUS_M = 0.5
SNAP_M = 0.3


def read_log(path: Path = LOG):
    """The log as a :class:`topomap.logs.ScanLog`."""
    from topomap.logs import read_recording

    return read_recording(path)


def pose_truth(grid, xy: np.ndarray, classes: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(truth class index per pose, −1 = none; doorway-pose mask) from the ground truth."""
    from PIL import Image
    from scipy import ndimage

    gt = np.asarray(Image.open(GT).convert("L")) > 250
    if gt.shape != grid.free.shape:
        raise SystemExit(f"{GT}: size {gt.shape} differs from the map {grid.free.shape}")
    comp, n = ndimage.label(gt, structure=np.ones((3, 3)))
    corridor = np.zeros(n + 1, dtype=bool)
    for k, sl in enumerate(ndimage.find_objects(comp), start=1):
        h, w = sl[0].stop - sl[0].start, sl[1].stop - sl[1].start
        corridor[k] = w >= 4 * h or h >= 4 * w
    dist, (ir, ic) = ndimage.distance_transform_edt(comp == 0, return_indices=True)
    rows, cols = grid.world_to_cell(xy[:, 0], xy[:, 1])
    rows = np.clip(rows, 0, gt.shape[0] - 1)
    cols = np.clip(cols, 0, gt.shape[1] - 1)
    near = dist[rows, cols] * grid.resolution <= SNAP_M
    seg = np.where(near, comp[ir[rows, cols], ic[rows, cols]], 0)
    room, corr, door = (classes.index(c) for c in ("room", "corridor", "doorway"))
    truth = np.where(seg == 0, -1, np.where(corridor[seg], corr, room))
    # crossings: consecutive poses with truth in different segments, at least one a room
    a, b = seg[:-1], seg[1:]
    cross = (a > 0) & (b > 0) & (a != b) & ~(corridor[a] & corridor[b])
    points = 0.5 * (xy[:-1][cross] + xy[1:][cross])
    doorway = np.zeros(len(xy), dtype=bool)
    for p in points:
        doorway |= np.hypot(*(xy - p).T) <= DOOR_RADIUS_M
    truth = np.where(doorway & (truth >= 0), door, truth)
    return truth, doorway


def rates(pred: np.ndarray, truth: np.ndarray, doorway: np.ndarray) -> tuple[float, float]:
    ok = truth >= 0
    keep = ok & ~doorway
    return 100 * float(np.mean(pred[ok] == truth[ok])), 100 * float(np.mean(pred[keep] == truth[keep]))


def main(argv: list[str] | None = None) -> None:
    from topomap.config import load_config
    from topomap.features import compute_features
    from topomap.grid import load_map
    from topomap.logs import resample_scans
    from topomap.model import load_model
    from topomap.sensor import recorded_scans

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model-360", type=Path, default=None,
                    help="360° model for the recorded scans (default: the shipped real-laser model, as track picks)")
    ap.add_argument("--model-180", type=Path, default=None,
                    help="180° model (default: the shipped topomap/data/default_model_180.json, if any)")
    ap.add_argument("--every", type=int, default=1, help="use every N-th scan (quick look)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a setting, as topomap track --set (e.g. hmm.lag_m=0)")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    grid = load_map(MAP_YAML)
    log = read_log()
    if args.every > 1:
        import dataclasses

        keep = slice(None, None, args.every)
        log = dataclasses.replace(log, ranges=log.ranges[keep], poses=log.poses[keep],
                                  robot_poses=log.robot_poses[keep], timestamps=log.timestamps[keep],
                                  ids=log.ids[keep])
    xy = log.poses[:, :2].copy()
    heading = log.poses[:, 2].copy()
    cfg = load_config(None, args.set)
    from topomap.model import load_shipped_model

    m360 = load_model(args.model_360) if args.model_360 else load_shipped_model("laser")
    exact = m360 if args.model_360 else load_model(None)  # for exact simulated scans
    p180 = args.model_180 or ROOT / "topomap" / "data" / "default_model_180.json"
    m180 = load_model(p180) if Path(p180).is_file() else None
    truth, doorway = pose_truth(grid, xy, m360.classes)
    have = truth >= 0
    k = len(m360.classes)
    shares = np.bincount(truth[have], minlength=k) / have.sum()
    print(f"# Freiburg 079: {len(log)} scans, {have.sum()} with truth, {doorway[have].sum()} doorway poses; "
          f"truth shares " + ", ".join(f"{c} {100 * s:.1f} %" for c, s in zip(m360.classes, shares)))
    print(f"# always 'corridor': {100 * shares[m360.classes.index('corridor')]:.1f} %; {load()}")
    blocking = grid.blocking(unknown_blocks=cfg.map.unknown_blocks_beams)

    def run(name, model, scans):
        z = model.histogram(compute_features(scans, spec=model.features))
        raw = np.argmax(z, axis=1)
        filt = np.argmax(model.hmm_belief(z, xy, cfg.hmm), axis=1)  # the filter of topomap track
        r_all, r_nod = rates(raw, truth, doorway)
        h_all, h_nod = rates(filt, truth, doorway)
        pred_sh = np.bincount(raw[have], minlength=k) / have.sum()
        print(f"{name:34s} {r_all:7.1f} {r_nod:9.1f} {h_all:7.1f} {h_nod:9.1f}   "
              + " ".join(f"{100 * s:5.1f}" for s in pred_sh), flush=True)

    print(f"{'variant':34s} {'raw %':>7s} {'raw -door':>9s} {'HMM %':>7s} {'HMM -door':>9s}   raw shares "
          + " ".join(c[:5] for c in m360.classes))
    n360 = m360.sensor.n_beams
    old = np.minimum(resample_scans(log, n360)[0], m360.sensor.max_range_m)  # inf (unseen, no return) → max
    run("360 model + max-range fill (old)", m360, old)
    done, _ = recorded_scans(log, m360.sensor, grid=grid, complete=True,
                             unknown_blocks=cfg.map.unknown_blocks_beams)
    run("360 model + complete-from-map", m360, done)
    done_max, _ = recorded_scans(log, m360.sensor, grid=grid, complete=True, no_return="max_range",
                                 unknown_blocks=cfg.map.unknown_blocks_beams)
    run("  the same, no return = max range", m360, done_max)
    if m180 is not None:
        rec, cov = recorded_scans(log, m180.sensor)
        run(f"180 model ({Path(p180).name})", m180, rec)
        run("  the same, no return = max range", m180, recorded_scans(log, m180.sensor, no_return="max_range")[0])
    from topomap.sensor import _nearest_free

    rows, cols = grid.world_to_cell(xy[:, 0], xy[:, 1])
    rows, cols = _nearest_free(grid.free, rows, cols)
    sim = exact.sensor.cast(blocking, rows, cols, heading, resolution=grid.resolution)
    run("simulated 360 scans, " + ("360 model" if args.model_360 else "default model"), exact, sim)
    if exact is not m360:
        run("  the same, real-laser 360 model", m360, sim)
    if m180 is not None:
        run("simulated 180 scans, 180 model", m180, m180.sensor.cast(blocking, rows, cols, heading,
                                                                      resolution=grid.resolution))
    print(f"# {time.perf_counter() - t0:.1f} s; {load()}")


if __name__ == "__main__":
    main()
