"""Slow, obviously correct references for topomap.logs: CARMEN lines by str.split and float()."""

import gzip
import math

import numpy as np


def naive_carmen_scans(path, kind):
    """(ranges, tail, line_nos) of every ``kind`` line: ranges as recorded, tail = the numbers after them.

    FLASER tail: x y theta odom_x odom_y odom_theta ts. ROBOTLASER1 tail: 11 pose/velocity
    fields then ts. RAWLASER1 tail: ts.
    """
    opener = gzip.open if str(path).endswith(".gz") else open
    with opener(path, "rt") as fh:
        lines = fh.read().split("\n")
    ranges, tails, nos = [], [], []
    for no, line in enumerate(lines, start=1):
        tok = line.split()
        if not tok or tok[0] != kind:
            continue
        if kind == "FLASER":
            n = int(tok[1])
            ranges.append([float(t) for t in tok[2:2 + n]])
            tails.append([float(t) for t in tok[2 + n:2 + n + 7]])
        else:
            n = int(tok[8])
            ranges.append([float(t) for t in tok[9:9 + n]])
            m = int(tok[9 + n])
            k = 12 if kind == "ROBOTLASER1" else 1
            tails.append([float(t) for t in tok[10 + n + m:10 + n + m + k]])
        nos.append(no)
    return np.array(ranges), np.array(tails), np.array(nos)


def naive_pose_at(t, pose_t, poses, max_gap):
    """The pose at time t by a loop: interpolate between the neighbours within max_gap, else nearest."""
    before = [i for i in range(len(pose_t)) if pose_t[i] <= t]
    after = [i for i in range(len(pose_t)) if pose_t[i] >= t]
    i0 = max(before, key=lambda i: (pose_t[i], i)) if before else None
    i1 = min(after, key=lambda i: (pose_t[i], -i)) if after else None
    d0 = t - pose_t[i0] if i0 is not None else math.inf
    d1 = pose_t[i1] - t if i1 is not None else math.inf
    if min(d0, d1) > max_gap:
        return None
    if min(d0, d1) == 0:
        return tuple(poses[i0] if d0 == 0 else poses[i1])
    if d0 <= max_gap and d1 <= max_gap:
        w = d0 / (d0 + d1)
        a, b = poses[i0], poses[i1]
        dth = math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2]))
        th = a[2] + w * dth
        return (a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), math.atan2(math.sin(th), math.cos(th)))
    return tuple(poses[i0] if d0 <= d1 else poses[i1])
