"""Slow, obviously correct laser features: one scan at a time, plain numpy.

Independent of the kernels in :mod:`topomap.features` where it matters: area moments come
from a fan of triangles integrated with a quadrature rule exact for cubics (not Green's
theorem), the minima are found run by run and ordered with ``np.sort`` / brute force over
pairs, the sums use numpy's own reductions. The degenerate-case rules are the ones written
in the module docstring of :mod:`topomap.features`.
"""

from __future__ import annotations

import math

import numpy as np

# Strang–Fix degree-3 rule on a triangle: barycentric points and weights (sum 1).
_QUAD_BARY = np.array([[1 / 3, 1 / 3, 1 / 3], [0.6, 0.2, 0.2], [0.2, 0.6, 0.2], [0.2, 0.2, 0.6]])
_QUAD_W = np.array([-27 / 48, 25 / 48, 25 / 48, 25 / 48])


def _fmt(v: float) -> str:
    text = repr(float(v))
    return text[:-2] if text.endswith(".0") else text


def _ratio_like(a: float, b: float) -> float:
    """a / b for like quantities with a ≤ b: 0/0 counts as equal, 1."""
    return a / b if b > 0 else 1.0


def _ratio(a: float, b: float) -> float:
    return a / b if b != 0 else 0.0


def _deepest_pair(minima: list) -> tuple[float, float]:
    """(distance m, angle °) between the two deepest of ``minima`` [(length, direction rad)],
    by brute force over pairs; angles between directions are geometric (at most 180°)."""
    if len(minima) < 2:
        return 0.0, 0.0

    def sep(a, b):
        g = abs(a - b) % (2 * math.pi)
        return min(g, 2 * math.pi - g)

    levels = np.sort(np.unique([v for v, _ in minima]))
    deepest = [a for v, a in minima if v == levels[0]]
    if len(deepest) >= 2:
        va = vb = levels[0]
        ang = min(sep(a, b) for k, a in enumerate(deepest) for b in deepest[k + 1 :])
    else:
        va, vb = levels[0], levels[1]
        ang = min(sep(deepest[0], a) for v, a in minima if v == vb)
    pa = va * np.array([1.0, 0.0])
    pb = vb * np.array([math.cos(ang), math.sin(ang)])
    return float(np.linalg.norm(pa - pb)), math.degrees(ang)


def naive_minima_arc(d: np.ndarray, step: float) -> tuple[float, float]:
    """(distance m, angle °) between the two deepest local minima of an arc scan (no wrap):
    runs touching an end are not minima, angles are geometric (at most 180°)."""
    m = len(d)
    minima = []  # (length, direction rad along the arc)
    i = 0
    while i < m:
        run = 1
        while i + run < m and d[i + run] == d[i]:
            run += 1
        if i > 0 and i + run < m and d[i - 1] > d[i] and d[i + run] > d[i]:
            minima.append((float(d[i]), (i + (run - 1) / 2) * step))
        i += run
    return _deepest_pair(minima)


def naive_minima(d: np.ndarray) -> tuple[float, float]:
    """(distance m, angle °) between the two deepest cyclic local minima, by brute force."""
    m = len(d)
    step = 2 * math.pi / m
    if np.all(d == d[0]):
        return 0.0, 0.0
    start = next(i for i in range(m) if d[i] != d[i - 1])
    minima = []  # (length, angle rad)
    i = start
    while i < start + m:
        run = 1
        while d[(i + run) % m] == d[i % m]:
            run += 1
        if d[(i - 1) % m] > d[i % m] and d[(i + run) % m] > d[i % m]:
            minima.append((float(d[i % m]), (i + (run - 1) / 2) * step % (2 * math.pi)))
        i += run
    return _deepest_pair(minima)


def _fan_moments(px: np.ndarray, py: np.ndarray, cx: float, cy: float, orders, *, cyclic: bool = True):
    """∫∫_P (x−cx)^p (y−cy)^q over the fan of triangles (0, p_i, p_{i+1}) (cyclic: also
    (0, p_M, p_1); an arc's polygon closed through the origin is the fan without it)."""
    if cyclic:
        qx = np.roll(px, -1)
        qy = np.roll(py, -1)
    else:
        px, py, qx, qy = px[:-1], py[:-1], px[1:], py[1:]
    tri_area = 0.5 * (px * qy - qx * py)  # signed, ≥ 0 for a star-shaped CCW scan
    out = {}
    for p, q in orders:
        total = 0.0
        for (l0, l1, l2), w in zip(_QUAD_BARY, _QUAD_W):
            x = l0 * 0.0 + l1 * px + l2 * qx
            y = l0 * 0.0 + l1 * py + l2 * qy
            total += w * np.sum(tri_area * (x - cx) ** p * (y - cy) ** q)
        out[(p, q)] = total
    return out


def naive_features(ranges: np.ndarray, *, max_range: float = 30.0, clip=(1.0, 2.0, 4.0, 8.0),
                   gaps=(0.25, 0.5, 1.0, 2.0), taus=(0.5, 0.75), fov_deg: float = 360.0) -> dict[str, float]:
    """Every feature of one scan ``ranges: (M,)`` metres, by name.

    ``fov_deg < 360``: an arc scan of M beams ``fov/(M − 1)`` apart (topomap.features module
    docstring): pairs without wrap-around, the polygon closed through the origin."""
    d = np.minimum(np.asarray(ranges, dtype=np.float64), max_range)
    m = len(d)
    cyclic = fov_deg >= 360
    if cyclic:
        da, dn = d, np.roll(d, -1)
        step = 2 * np.pi / m
    else:
        da, dn = d[:-1], d[1:]
        step = math.radians(fov_deg) / (m - 1)
    f: dict[str, float] = {}
    delta = np.abs(da - dn)
    f["delta_mean"], f["delta_std"] = delta.mean(), delta.std()
    for t in clip:
        dc = np.abs(np.minimum(da, t) - np.minimum(dn, t))
        f[f"delta_clip_{_fmt(t)}m_mean"], f[f"delta_clip_{_fmt(t)}m_std"] = dc.mean(), dc.std()
    f["d_mean"], f["d_std"] = d.mean(), d.std()
    for t in gaps:
        f[f"gaps_{_fmt(t)}m"] = float(np.count_nonzero(delta > t))
    lo, hi = np.minimum(da, dn), np.maximum(da, dn)
    rho = np.array([_ratio_like(a, b) for a, b in zip(lo, hi)])
    f["rho_mean"], f["rho_std"] = rho.mean(), rho.std()
    dmax = d.max()
    dnorm = d / dmax if dmax > 0 else np.ones(m)
    f["d_norm_mean"], f["d_norm_std"] = dnorm.mean(), dnorm.std()
    for t in taus:
        f[f"rel_gaps_{_fmt(t)}"] = float(np.count_nonzero(rho < t))
    mu, sd = d.mean(), d.std()
    f["kurtosis"] = float(np.sum((d - mu) ** 4) / (m * sd**4) - 3) if sd > 1e-9 * mu else 0.0
    f["minima_distance"], f["minima_angle_deg"] = naive_minima(d) if cyclic else naive_minima_arc(d, step)

    theta = step * np.arange(m)
    px, py = d * np.cos(theta), d * np.sin(theta)
    # the polygon's vertices: the end points, and for an arc the origin
    vx, vy = (px, py) if cyclic else (np.append(px, 0.0), np.append(py, 0.0))
    area = 0.5 * np.sum(vx * np.roll(vy, -1) - np.roll(vx, -1) * vy)  # shoelace
    perim = np.sum(np.hypot(np.roll(vx, -1) - vx, np.roll(vy, -1) - vy))
    f["area"], f["perimeter"] = area, perim
    f["area_per_perimeter"] = _ratio(area, perim)
    f["circularity"] = perim**2 / area if area > 0 else 0.0
    f["isoperimetric_quotient"] = _ratio(4 * np.pi * area, perim**2)

    degenerate = not area > 1e-12 * dmax**2
    if degenerate:
        cx = cy = 0.0
    else:
        first = _fan_moments(px, py, 0.0, 0.0, [(0, 0), (1, 0), (0, 1)], cyclic=cyclic)
        cx, cy = first[(1, 0)] / first[(0, 0)], first[(0, 1)] / first[(0, 0)]
    r = np.hypot(px - cx, py - cy)
    f["centroid_dist_mean"], f["centroid_dist_std"] = r.mean(), r.std()
    f["centroid_dist_norm_mean"] = _ratio_like(r.mean(), r.max())
    f["centroid_dist_norm_std"] = r.std() / r.max() if r.max() > 0 else 0.0

    names = ["major_axis", "minor_axis", "axis_ratio"] + [f"hu_{k}" for k in range(1, 8)]
    names += ["compactness", "eccentricity"]
    if degenerate:
        f.update({n: 0.0 for n in names})
        f["axis_ratio"] = 1.0
        return f
    mom = _fan_moments(px, py, cx, cy, [(0, 0), (2, 0), (0, 2), (1, 1), (3, 0), (0, 3), (2, 1), (1, 2)],
                       cyclic=cyclic)
    u00 = mom[(0, 0)]
    cov = np.array([[mom[(2, 0)], mom[(1, 1)]], [mom[(1, 1)], mom[(0, 2)]]])
    lam2, lam1 = np.clip(np.linalg.eigvalsh(cov), 0, None)
    major, minor = 4 * math.sqrt(lam1 / u00), 4 * math.sqrt(lam2 / u00)
    f["major_axis"], f["minor_axis"] = major, minor
    f["axis_ratio"] = min(major / minor, 1e6) if minor > 0 else 1e6
    eta = {pq: v / u00 ** (1 + sum(pq) / 2) for pq, v in mom.items()}
    n20, n02, n11 = eta[(2, 0)], eta[(0, 2)], eta[(1, 1)]
    n30, n03, n21, n12 = eta[(3, 0)], eta[(0, 3)], eta[(2, 1)], eta[(1, 2)]
    f["hu_1"] = n20 + n02
    f["hu_2"] = (n20 - n02) ** 2 + 4 * n11**2
    f["hu_3"] = (n30 - 3 * n12) ** 2 + (3 * n21 - n03) ** 2
    f["hu_4"] = (n30 + n12) ** 2 + (n21 + n03) ** 2
    f["hu_5"] = ((n30 - 3 * n12) * (n30 + n12) * ((n30 + n12) ** 2 - 3 * (n21 + n03) ** 2)
                 + (3 * n21 - n03) * (n21 + n03) * (3 * (n30 + n12) ** 2 - (n21 + n03) ** 2))
    f["hu_6"] = ((n20 - n02) * ((n30 + n12) ** 2 - (n21 + n03) ** 2)
                 + 4 * n11 * (n30 + n12) * (n21 + n03))
    f["hu_7"] = abs((3 * n21 - n03) * (n30 + n12) * ((n30 + n12) ** 2 - 3 * (n21 + n03) ** 2)
                    - (n30 - 3 * n12) * (n21 + n03) * (3 * (n30 + n12) ** 2 - (n21 + n03) ** 2))
    tr = mom[(2, 0)] + mom[(0, 2)]
    f["compactness"] = _ratio(u00, tr)
    f["eccentricity"] = _ratio(math.sqrt((mom[(2, 0)] - mom[(0, 2)]) ** 2 + 4 * mom[(1, 1)] ** 2), tr)
    return {k: float(v) for k, v in f.items()}
