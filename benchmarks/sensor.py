"""Robustness to the sensor: per-pose rate vs range noise, dropouts, short returns and field of view.

    python benchmarks/sensor.py [--model-360 M] [--model-180 M] [--poses N] [--seed S] [--no-return max_range]

Poses: ``--poses`` random free cells of each of the seven labelled real maps
(``../shared/data/ipa/labeled/``), each with a random heading. At each pose the exact 360° scan
is cast once in the map; every condition then degrades it with :class:`topomap.sensor.Sensor`
(the same code training uses) and classifies it with the raw decision list (argmax, no HMM).
The rate is the share of poses whose class is the labelled one, mean over the maps.

Variants (columns):

* ``360``: the 360° model on the degraded 360° scan;
* ``180``: the 180° front-laser model on the degraded front half;
* ``180+map``: the 360° model on the degraded front half completed with the exact rear half
  from the map (``track --complete-from-map`` with a perfect map and pose).

Rows: one realism setting at a time (the others 0): Gaussian range noise σ (m), dropout
probability (a beam without return, read as ``track`` reads one: ``--no-return``, default
interpolate, the setting ``track.no_return``), short-return probability (exponential, mean 1.5 m,
truncated at the true range).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import IPA_LEGEND, LABELED, ROOT, load  # noqa: E402

NOISE = (0.0, 0.01, 0.03, 0.05, 0.1)
DROPOUT = (0.02, 0.05, 0.1, 0.2)
SHORT = (0.05, 0.1, 0.2, 0.3)
SHORT_MEAN_M = 1.5


def main(argv: list[str] | None = None) -> None:
    from topomap.features import compute_features
    from topomap.legend import load_legend
    from topomap.model import load_model
    from topomap.raycast import cast_scans
    from topomap.training import read_labelled_map

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model-360", type=Path, default=None)
    ap.add_argument("--model-180", type=Path, default=ROOT / "topomap" / "data" / "default_model_180.json")
    ap.add_argument("--poses", type=int, default=1000, help="poses per map")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-return", choices=("interpolate", "max_range"), default="interpolate",
                    help="how a dropout is read (track.no_return)")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    legend = load_legend(IPA_LEGEND)
    m360 = load_model(args.model_360)
    m180 = load_model(args.model_180)
    rng = np.random.default_rng(args.seed)
    maps = []
    for p in sorted(LABELED.glob("*.png")):
        lab = read_labelled_map(p, legend)
        rows, cols = np.nonzero(lab.free)
        pick = rng.choice(len(rows), size=min(args.poses, len(rows)), replace=False)
        r, c = rows[pick], cols[pick]
        full = cast_scans(~lab.free, r, c, resolution=lab.resolution, n_beams=m360.sensor.n_cast,
                          max_range=m360.sensor.max_range_m)
        heading = rng.integers(0, m360.sensor.n_cast, size=len(r))
        full = m360.sensor.sector(full, heading)  # beam k at heading + k steps
        maps.append((p.stem.removeprefix("training_"), full, lab.labels[r, c]))
    print(f"# {len(maps)} labelled maps x {args.poses} poses; models {args.model_360 or 'default'} and "
          f"{args.model_180.name}; {load()}")

    s360 = m360.sensor.geometry()
    s180 = m180.sensor.geometry()
    front = (np.arange(s180.n_beams) - s180.n_beams // 2) % s360.n_cast  # the 180° front in a 360° scan
    if s180.step_deg != s360.step_deg:
        raise SystemExit("the two models must have the same angular step")

    def rate(model, scans, truth):
        return float(np.mean(np.argmax(model.histogram(compute_features(scans, spec=model.features)), 1) == truth))

    def row(name, **realism):
        g = np.random.default_rng(args.seed + 1)
        out = []
        for _name, full, truth in maps:
            deg = s360.with_realism(**realism).degrade(full, g, no_return=args.no_return)
            half = deg[:, front]
            done = full.copy()
            done[:, front] = half
            out.append((rate(m360, deg, truth), rate(m180, half, truth), rate(m360, done, truth)))
        a = 100 * np.mean(out, axis=0)
        print(f"{name:28s} {a[0]:7.1f} {a[1]:7.1f} {a[2]:9.1f}", flush=True)

    print(f"{'condition':28s} {'360':>7s} {'180':>7s} {'180+map':>9s}   (raw per-pose %, mean over maps)")
    for s in NOISE:
        row(f"range noise {s:g} m", range_noise_m=s)
    for p in DROPOUT:
        row(f"dropout {p:g}", dropout_prob=p)
    for p in SHORT:
        row(f"short returns {p:g} (mean {SHORT_MEAN_M:g} m)", short_return_prob=p, short_return_mean_m=SHORT_MEAN_M)
    row("SICK-like: 0.02 m, 0.02, 0.05", range_noise_m=0.02, dropout_prob=0.02, short_return_prob=0.05,
        short_return_mean_m=SHORT_MEAN_M)
    print(f"# {time.perf_counter() - t0:.1f} s; {load()}")


if __name__ == "__main__":
    main()
