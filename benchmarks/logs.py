"""How fast recorded scans are read: the shared CARMEN logs, and the Freiburg 079 log as ROS bags.

    .venv/bin/python benchmarks/logs.py [--runs 5]

For each log in ``../shared/data/logs/``: scans, layout, and the median wall and CPU time
(user + system) of ``read_carmen`` over ``--runs`` runs after a warm-up (the warm-up loads the
numba kernels). Then the 4,791 scans and poses of ``freiburg-079-in-map.clf.gz`` are written as
a ROS 1 bag and ROS 2 sqlite3 and mcap bags (``sensor_msgs/LaserScan`` + ``/amcl_pose``, with
rosbags' writer) and read back with ``read_bag``, timed the same way; the ranges and poses read
back are checked equal to the log's. The machine is shared: the load average is printed.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.bagwriter import FORMATS, Bag, bag_path  # noqa: E402
from topomap.bags import read_bag  # noqa: E402
from topomap.logs import read_carmen  # noqa: E402

LOGS = ROOT.parent / "shared" / "data" / "logs"


def _cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def timed(fn, runs):
    fn()  # warm-up: numba kernels, file cache
    wall, cpu = [], []
    for _ in range(runs):
        t, c = time.perf_counter(), _cpu()
        out = fn()
        wall.append(time.perf_counter() - t)
        cpu.append(_cpu() - c)
    return out, statistics.median(wall), statistics.median(cpu)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args(argv)
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    print(f"{'log':34} {'kind':12} {'scans':>6} {'layout':28} {'wall s':>7} {'CPU s':>6}")
    for path in sorted(LOGS.glob("*.gz")):
        log, wall, cpu = timed(lambda p=path: read_carmen(p), args.runs)
        print(f"{path.name:34} {log.kind:12} {len(log):6d} {log.layout.describe():28} {wall:7.3f} {cpu:6.3f}")
    src = read_carmen(LOGS / "freiburg-079-in-map.clf.gz")
    lay = src.layout
    with tempfile.TemporaryDirectory() as tmp:
        for fmt in FORMATS:
            b = Bag(fmt)
            for i in range(len(src)):
                t = 1000.0 + float(src.timestamps[i])
                r = np.where(np.isinf(src.ranges[i]), np.float32(np.inf), src.ranges[i])
                b.scan(t, r, a0=lay.start_angle, inc=lay.angular_resolution, rmin=0.0, rmax=lay.max_range)
                x, y, th = (float(v) for v in src.poses[i])
                b.pose(t, x, y, th)
            p = b.write(bag_path(tmp, fmt, stem=f"freiburg79_{fmt}"))
            size = sum(f.stat().st_size for f in ([p] if p.is_file() else p.iterdir()))
            log, wall, cpu = timed(lambda p=p: read_bag(p), args.runs)
            assert np.array_equal(log.ranges, src.ranges) and np.allclose(log.poses, src.poses, atol=1e-9)
            print(f"{'freiburg-079 as ' + fmt:34} {log.kind:12} {len(log):6d} {log.layout.describe():28} "
                  f"{wall:7.3f} {cpu:6.3f}   ({size / 1e6:.1f} MB)")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
