"""The largest benchmark size: build a 2050 × 2314 map, time it and measure peak memory.

The map is tiled from the shared benchmark plans (``../shared/data/ipa/maps/``) into a
temporary folder, then ``topomap build`` runs as a separate process so that its peak
resident memory (ru_maxrss) is its own. Issue targets: under 15 s, peak memory under 2 GB.

    python benchmarks/large.py [--runs 3] [--rotate DEG] [--set KEY=VALUE]...

``--rotate`` turns the tiled map by DEG counter-clockwise first (benchmarks/invariance.py's
transform: 4 x 4 samples per cell, occupied when more than a quarter are; the output holds the
whole turned map), e.g. to time the pose normalisation of ``map.align``.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import MAPS, ROOT, load  # noqa: E402

H, W = 2050, 2314


def make_map(folder: Path, rotate_deg: float = 0.0) -> Path:
    from PIL import Image

    tiles = [np.asarray(Image.open(MAPS / f"{n}.png").convert("L")) for n in ("office_c", "office_e", "office_a", "NLB")]
    canvas = np.zeros((H, W), dtype=np.uint8)
    r = 0
    i = 0
    while r < H:
        c = 0
        row_h = 0
        while c < W:
            t = tiles[i % len(tiles)]
            i += 1
            h, w = min(t.shape[0], H - r), min(t.shape[1], W - c)
            canvas[r:r + h, c:c + w] = t[:h, :w]
            c += w
            row_h = max(row_h, h)
        r += row_h
    if rotate_deg:
        from benchmarks.invariance import transform_free

        canvas = np.where(transform_free(canvas >= 250, rotate_deg, 1.0), 255, 0).astype(np.uint8)
    path = folder / "large.png"
    Image.fromarray(canvas).save(path)
    (folder / "large.yaml").write_text(
        "image: large.png\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.02\nfree_thresh: 0.02\nmode: trinary\n")
    return folder / "large.yaml"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--rotate", type=float, default=0.0, help="turn the map by this many degrees first")
    ap.add_argument("--set", action="append", default=[], help="a setting for topomap build")
    args = ap.parse_args()
    exe = Path(sys.executable).with_name("topomap")
    extra = [a for kv in args.set for a in ("--set", kv)]
    print(f"# large map {W} × {H}, turned {args.rotate:g}°, settings {args.set}, {load()}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        yaml_path = make_map(folder, args.rotate)
        info = subprocess.run([str(exe), "info", str(yaml_path), "--json"], capture_output=True, text=True, check=True)
        print("# " + " ".join(line.strip() for line in info.stdout.splitlines() if "n_free" in line))
        times, cpus = [], []
        for i in range(args.runs):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            busy = load()  # before the run: what the neighbours were doing
            t = time.perf_counter()
            subprocess.run([str(exe), "build", str(yaml_path), "-o", str(folder / "g.graphml"), "--overwrite",
                            "--overlay", str(folder / "o.png"), "-q", *extra], check=True, cwd=ROOT)
            times.append(time.perf_counter() - t)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpus.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
            print(f"run {i + 1}: {times[-1]:.2f} s wall, {cpus[-1]:.1f} s CPU (before it: {busy})", flush=True)
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(f"build of the {W} × {H} map: median {statistics.median(times):.2f} s over {args.runs} runs "
          f"(whole process, incl. start-up and writing graph + overlay), median CPU "
          f"{statistics.median(cpus):.1f} s (user + system, both threads); peak RSS {peak_mb:.0f} MB")
    print(f"# {load()}")


if __name__ == "__main__":
    main()
