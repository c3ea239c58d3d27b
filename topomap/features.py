"""Rotation-invariant single-valued laser features (DESIGN §3, paper Table 1.1).

One scan ``d_1 … d_M`` (metres, beam ``k`` at angle ``2πk/M`` counter-clockwise from +x,
indices cyclic) becomes one row of single-valued features. The feature list is data: a
:class:`FeatureSpec` holds the parameters and the scan settings the features assume, gives
the column names, round-trips through a dict (it is stored in every model) and refuses a
model trained on other features or scan settings (:meth:`FeatureSpec.check_compatible`).

Definitions (``Δ_i = |d_i − d_{i+1}|``, ``ρ_i = min(d_i, d_{i+1}) / max(d_i, d_{i+1})``,
``P`` the closed polygon of the beam end points ``p_i = d_i (cos θ_i, sin θ_i)``, all
standard deviations are population ones, ``ddof = 0``):

* beams longer than ``max_range_m`` (and ``+inf``) count as ``max_range_m``, as the
  simulated scans do; NaN or negative lengths are refused;
* ``delta_clip_{θ}m_*`` clip the beams at ``θ`` before taking ``Δ``;
* ``gaps_{θ}m = #{Δ_i > θ}``; ``rel_gaps_{τ} = #{ρ_i < τ}`` (Table 1.1 #5);
* ``kurtosis = Σ(d_i − d̄)⁴ / (M σ⁴) − 3`` (Table 1.1 #6);
* ``minima_distance`` / ``minima_angle_deg``: distance between the end points of the two
  deepest local minima of ``d`` and the angle between their directions (0…180°). A local
  minimum is a maximal cyclic run of equal beams whose two neighbours are both strictly
  longer; it sits at the run's middle direction (half-way between two beams for an
  even run). The deepest is the one with the smallest length. Ties: if several minima share
  the smallest length, the pair of them with the smallest angular separation is taken;
  otherwise the second is, among the minima sharing the second smallest length, the one
  closest in angle to the first. Both rules only use lengths and angular separations, so
  the result is invariant to rotation and mirroring. Fewer than two minima give 0 and 0
  (a constant scan has none);
* polygon moments are exact (Green's theorem), computed about the area centroid in a
  frame scaled by ``max d`` so that high orders neither overflow nor underflow;
  ``major_axis``/``minor_axis`` are the full axis lengths ``4 sqrt(λ/μ00)`` of the ellipse
  with the same second moments (``λ`` the eigenvalues of ``[[μ20, μ11], [μ11, μ02]]``),
  ``axis_ratio = major/minor``; ``hu_1 … hu_7`` are Hu's invariants of the normalised
  central moments ``η_pq = μ_pq / μ00^(1 + (p+q)/2)``, with ``|hu_7|`` so that mirroring does
  not flip its sign; ``compactness = μ00 / (μ20 + μ02)`` (1/m², as DESIGN §3 writes it) and
  ``eccentricity = sqrt((μ20 − μ02)² + 4μ11²) / (μ20 + μ02)``.

Partial scans (a field of view under 360°, ``FeatureSpec.fov_deg``). The beams then span an
arc, ``d_1 … d_M`` from one end to the other, ``fov / (M − 1)`` apart, and every feature is
defined on the beams that exist; no direction outside the arc is ever filled in (and never
with the maximum range):

* nothing wraps: ``Δ_i`` and ``ρ_i`` exist for the ``M − 1`` neighbouring pairs
  ``i = 1 … M − 1`` only, and their means, deviations and counts are over those pairs; the
  beam statistics (``d``, ``d / max d``, kurtosis) are over the ``M`` beams as before;
* a local minimum needs a strictly longer beam on both sides, so a run of equal beams that
  touches an end of the arc is not one; the angle between two minima is the geometric one,
  ``min(s, 360° − s)`` for their separation ``s`` along the arc;
* ``P`` is the polygon of the beam end points closed through the scan origin (the robot):
  ``0, p_1, …, p_M, 0``. It is the region the scan saw, a fan of ``M − 1`` triangles, so its
  area and moments are those of the seen sector; the perimeter includes the two edges
  ``|p_1| = d_1`` and ``|p_M| = d_M`` back to the origin. The centroid distances are over
  the ``M`` beam end points (the origin is not a measurement).

A 360° scan is the cyclic case above, computed exactly as before partial scans existed.

Degenerate scans never give NaN or inf. The rules:

* a ratio of two like quantities that can only be equal when its denominator is 0 is 1:
  ``ρ_i`` for ``d_i = d_{i+1} = 0``, ``d_i / max d`` when all beams are 0, the centroid
  distance over its maximum when all vertices sit on the centroid, ``axis_ratio`` when
  both axes are 0; ``axis_ratio`` is capped at :data:`AXIS_RATIO_CAP`;
* every other ratio with a zero denominator is 0 (``A/L``, ``L²/A``, ``4πA/L²``, compactness,
  eccentricity, the Hu invariants of a zero-area polygon);
* ``kurtosis`` is 0 when ``σ ≤ 10⁻⁹ d̄`` (a constant scan);
* a polygon with ``A ≤ 10⁻¹² (max d)²`` (no two neighbouring beams both non-zero, or all
  beams 0) has no area centroid: the centroid distances are then measured from the robot
  (the scan origin) and all moment features except ``area`` are 0 (``axis_ratio`` 1).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from topomap._jit import njit, num_threads, run_chunks
from topomap.errors import ConfigError, ModelError

__all__ = [
    "AXIS_RATIO_CAP",
    "FEATURE_SET",
    "FeatureSpec",
    "compute_features",
    "spec_from_config",
]

#: Identifies the feature definitions; bump it when a definition changes so old models refuse.
FEATURE_SET = "topomap-laser-v1"

#: ``axis_ratio`` of a polygon whose minor axis is 0 (or tinier than major / cap).
AXIS_RATIO_CAP = 1.0e6

# A polygon whose area is below this fraction of (max d)² counts as having no area.
_AREA_EPS = 1.0e-12
# Kurtosis is 0 when σ is below this fraction of the mean (a constant scan).
_SIGMA_EPS = 1.0e-9

_KERNEL_OPTS = dict(
    cache=True,
    # numpy error model: float division by zero gives inf/nan instead of a Python
    # exception check in the loop body, so the loops vectorise; every such result is
    # replaced by a select before it is used.
    error_model="numpy",
    # Re-association lets LLVM vectorise the sums; no 'nnan'/'ninf', the NaN check needs them.
    fastmath={"reassoc", "contract", "nsz"},
)


def _fmt(value: float) -> str:
    """``1.0 → '1'``, ``0.25 → '0.25'``: the shortest text that round-trips."""
    text = repr(float(value))
    return text[:-2] if text.endswith(".0") else text


# --------------------------------------------------------------------------- spec


@dataclass(frozen=True)
class FeatureSpec:
    """The feature list as data: parameters plus the scan settings the features assume.

    Parameters
    ----------
    n_beams : int
        Beams per scan (equal angles over 360°, beam 0 along +x).
    max_range_m : float
        Maximum beam length in metres; longer beams count as this long.
    clip_thresholds_m : tuple of float
        ``θ`` (m) of the ``delta_clip_{θ}m_mean/std`` features.
    gap_thresholds_m : tuple of float
        ``θ`` (m) of the ``gaps_{θ}m`` features.
    relative_gap_taus : tuple of float
        ``τ`` in (0, 1] of the ``rel_gaps_{τ}`` features.
    fov_deg : float
        Field of view of the scans in degrees. 360 (default): the ``n_beams`` beams go all
        round at ``360°/n_beams``. Less: they span an arc of ``fov_deg`` with a beam at each
        end, ``fov_deg / (n_beams − 1)`` apart, and the features are those of an arc scan
        (module docstring).

    Raises
    ------
    ConfigError
        If a setting is out of range (the message names it).
    """

    n_beams: int = 360
    max_range_m: float = 30.0
    clip_thresholds_m: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)
    gap_thresholds_m: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0)
    relative_gap_taus: tuple[float, ...] = (0.5, 0.75)
    fov_deg: float = 360.0

    def __post_init__(self) -> None:
        n = self.n_beams
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 8:
            raise ConfigError(f"features: n_beams must be an integer >= 8, found {n!r}")
        object.__setattr__(self, "n_beams", int(n))
        object.__setattr__(self, "max_range_m", _positive("max_range_m", self.max_range_m))
        fov = _positive("fov_deg", self.fov_deg)
        if fov > 360.0:
            raise ConfigError(f"features: fov_deg must be in (0, 360], found {self.fov_deg!r}")
        object.__setattr__(self, "fov_deg", fov)
        for key in _LIST_FIELDS:
            values = _value_tuple(key, getattr(self, key))
            if key == "relative_gap_taus" and any(v > 1.0 for v in values):
                raise ConfigError(f"features: {key} must lie in (0, 1], found {list(values)}")
            object.__setattr__(self, key, values)

    @property
    def names(self) -> tuple[str, ...]:
        """Column names of :func:`compute_features`, in order."""
        return _names(self.clip_thresholds_m, self.gap_thresholds_m, self.relative_gap_taus)

    @property
    def n_features(self) -> int:
        """Number of columns."""
        return len(self.names)

    @property
    def cyclic(self) -> bool:
        """True when the beams go all round (``fov_deg == 360``)."""
        return self.fov_deg >= 360.0

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON description (the feature-set id, settings and the column names).

        ``fov_deg`` is written only for an arc (< 360°), so 360° specs read and write
        exactly as before it existed.
        """
        d = {
            "feature_set": FEATURE_SET,
            "n_beams": self.n_beams,
            "max_range_m": self.max_range_m,
            "clip_thresholds_m": list(self.clip_thresholds_m),
            "gap_thresholds_m": list(self.gap_thresholds_m),
            "relative_gap_taus": list(self.relative_gap_taus),
            "names": list(self.names),
        }
        if not self.cyclic:
            d["fov_deg"] = self.fov_deg
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, where: str | None = None) -> "FeatureSpec":
        """Rebuild a spec from :meth:`to_dict` output, validating it.

        Parameters
        ----------
        d : mapping
            As written by :meth:`to_dict`; ``names``, if present, must match.
        where : str, optional
            What ``d`` came from (a file name), put in front of the messages.

        Raises
        ------
        ModelError
            On a missing or unknown key, a wrong type, an out-of-range value, another
            feature set, or names that differ from the ones these settings give.
        """
        pre = f"{where}: " if where else ""
        if not isinstance(d, Mapping):
            raise ModelError(f"{pre}features must be a mapping, found {type(d).__name__}")
        fs = d.get("feature_set")
        if fs != FEATURE_SET:
            raise ModelError(
                f"{pre}features were computed by feature set {fs!r}, this topomap computes {FEATURE_SET!r}"
            )
        fields = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(d) - set(fields) - {"feature_set", "names"})
        if unknown:
            raise ModelError(f"{pre}features: unknown setting(s) {', '.join(unknown)}")
        missing = [k for k in fields if k not in d and k not in _OPTIONAL_FIELDS]
        if missing:
            raise ModelError(f"{pre}features: setting(s) missing: {', '.join(missing)}")
        kwargs: dict[str, Any] = {}
        for key in fields:
            if key not in d:
                continue
            value = d[key]
            if key in _LIST_FIELDS:
                if not isinstance(value, (list, tuple)):
                    raise ModelError(f"{pre}features: {key} must be a list of numbers, found {value!r}")
                value = tuple(value)
            kwargs[key] = value
        try:
            spec = cls(**kwargs)
        except ConfigError as exc:
            raise ModelError(f"{pre}{exc}") from None
        if "names" in d and (not isinstance(d["names"], (list, tuple)) or list(d["names"]) != list(spec.names)):
            raise ModelError(f"{pre}features: the stored names do not match the ones its settings give")
        return spec

    def check_compatible(self, other: "FeatureSpec", *, mine: str = "model", theirs: str = "current settings") -> None:
        """Refuse to combine features computed under different settings.

        Raises
        ------
        ModelError
            Naming the first setting that differs, e.g.
            ``feature setting max_range_m is 30.0 in the model but 20.0 in the current settings``.
        """
        for f in dataclasses.fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            same = math.isclose(a, b, rel_tol=1e-9) if f.name in ("max_range_m", "fov_deg") else a == b
            if not same:
                raise ModelError(
                    f"feature setting {f.name} is {_show(a)} in the {mine} but {_show(b)} in the {theirs}; "
                    "retrain the model or use its settings"
                )


_LIST_FIELDS = ("clip_thresholds_m", "gap_thresholds_m", "relative_gap_taus")
# May be absent from a stored spec (written before it existed, or left out at its default).
_OPTIONAL_FIELDS = ("fov_deg",)


def _show(value: Any) -> str:
    return str(list(value)) if isinstance(value, tuple) else repr(value)


def _positive(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"features: {key} must be a number, found {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ConfigError(f"features: {key} must be a positive finite number, found {value!r}")
    return v


def _value_tuple(key: str, values: Any) -> tuple[float, ...]:
    if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        raise ConfigError(f"features: {key} must be a list of numbers, found {values!r}")
    out = tuple(_positive(key, v) for v in values)
    if len({_fmt(v) for v in out}) != len(out):
        raise ConfigError(f"features: {key} has repeated values {list(out)}")
    return out


@functools.lru_cache(maxsize=32)
def _names(clip: tuple, gaps: tuple, taus: tuple) -> tuple[str, ...]:
    # The order here is the order the kernel writes its columns in (_scan_features).
    names = ["delta_mean", "delta_std"]
    for t in clip:
        names += [f"delta_clip_{_fmt(t)}m_mean", f"delta_clip_{_fmt(t)}m_std"]
    names += ["d_mean", "d_std"]
    names += [f"gaps_{_fmt(t)}m" for t in gaps]
    names += ["rho_mean", "rho_std", "d_norm_mean", "d_norm_std"]
    names += [f"rel_gaps_{_fmt(t)}" for t in taus]
    names += ["kurtosis", "minima_distance", "minima_angle_deg"]
    names += ["area", "perimeter", "area_per_perimeter", "circularity", "isoperimetric_quotient"]
    names += ["centroid_dist_mean", "centroid_dist_std", "centroid_dist_norm_mean", "centroid_dist_norm_std"]
    names += ["major_axis", "minor_axis", "axis_ratio"]
    names += [f"hu_{k}" for k in range(1, 8)]
    names += ["compactness", "eccentricity"]
    return tuple(names)


def spec_from_config(cfg: Any) -> FeatureSpec:
    """Build the spec from the loaded configuration.

    Reads ``cfg.scan.n_beams``, ``cfg.scan.max_range_m``, the sensor (``cfg.sensor``: a field
    of view under 360° gives arc features on the sensor's beams) and, when present,
    ``cfg.features.clip_thresholds_m``, ``cfg.features.gap_thresholds_m`` and
    ``cfg.features.relative_gap_taus``; missing feature keys keep their defaults.
    """
    from topomap.sensor import sensor_from_config

    sensor = sensor_from_config(cfg) if hasattr(cfg, "sensor") else None
    kwargs: dict[str, Any] = {"n_beams": cfg.scan.n_beams, "max_range_m": cfg.scan.max_range_m}
    if sensor is not None and not sensor.full:  # an arc scan of the sensor's beams
        kwargs.update(n_beams=sensor.n_beams, fov_deg=sensor.fov_deg)
    feats = getattr(cfg, "features", None)
    for key in _LIST_FIELDS:
        if feats is not None and getattr(feats, key, None) is not None:
            kwargs[key] = tuple(getattr(feats, key))
    return FeatureSpec(**kwargs)


# --------------------------------------------------------------------------- kernels


@njit(cache=True, fastmath=True, inner=True)
def _max_of(a, n):
    """max(a[:n], 0) of values known to be finite and >= 0.

    Eight independent running maxima, so that the reduction is not one chain of dependent
    comparisons (~15 % of the whole kernel's time when it was); the result is the same.
    """
    v0 = 0.0
    v1 = 0.0
    v2 = 0.0
    v3 = 0.0
    v4 = 0.0
    v5 = 0.0
    v6 = 0.0
    v7 = 0.0
    i = 0
    while i + 8 <= n:
        v0 = v0 if v0 >= a[i] else a[i]
        v1 = v1 if v1 >= a[i + 1] else a[i + 1]
        v2 = v2 if v2 >= a[i + 2] else a[i + 2]
        v3 = v3 if v3 >= a[i + 3] else a[i + 3]
        v4 = v4 if v4 >= a[i + 4] else a[i + 4]
        v5 = v5 if v5 >= a[i + 5] else a[i + 5]
        v6 = v6 if v6 >= a[i + 6] else a[i + 6]
        v7 = v7 if v7 >= a[i + 7] else a[i + 7]
        i += 8
    while i < n:
        v0 = v0 if v0 >= a[i] else a[i]
        i += 1
    return max(max(max(v0, v1), max(v2, v3)), max(max(v4, v5), max(v6, v7)))


@njit(inner=True, **_KERNEL_OPTS)
def _scan_features(row, cos_t, sin_t, max_range, alpha, cyclic, clip_th, gap_th, taus, out, d, x, y, dl, rho, r,
                   mpos, mval):
    """Features of one scan into ``out``; returns the number of NaN/negative beams.

    ``alpha`` is the angle between neighbouring beams (radians). ``cyclic``: the beams go all
    round (``alpha = 2π/M``, beam M−1 neighbours beam 0); otherwise they span an arc of
    ``(M − 1) alpha``, there are M − 1 neighbour pairs and the polygon is closed through the
    scan origin (see the module docstring). ``d, x, y`` have length M + 2 (the closing
    vertices after the beams, so every edge i → i+1 is a straight loop), ``dl, rho, r``
    length M, ``mpos, mval`` length M: scratch space.
    """
    m = row.shape[0]
    fm = float(m)
    npair = m if cyclic else m - 1  # neighbour pairs (i, i+1)
    fp = float(npair)
    sin_a = np.sin(alpha)
    # x * x, not x ** 2 (here and below): the same product, without numba compiling its integer
    # power function for the kernel on a cold cache
    sin_h = np.sin(0.5 * alpha)
    chord2 = 4.0 * (sin_h * sin_h)  # |p_i − p_j|² = Δ² + chord2 · d_i d_j

    # Pass 0: clip at the maximum range, count bad beams, end points.
    nbad = 0
    for i in range(m):
        v = row[i]
        nbad += 0 if v >= 0.0 else 1  # NaN compares False
        v = min(v, max_range)
        d[i] = v
        x[i] = v * cos_t[i]
        y[i] = v * sin_t[i]
    d[m] = d[0]
    if cyclic:
        x[m] = x[0]
        y[m] = y[0]
    else:  # the arc's polygon: the beam end points, then the scan origin, then back to p_0
        x[m] = 0.0
        y[m] = 0.0
        x[m + 1] = x[0]
        y[m + 1] = y[0]

    # Pass 1: everything that needs only the beam pairs (i, i+1).
    if nbad > 0:
        return nbad  # the caller refuses the whole block
    d_max = _max_of(d, m)
    s_d = 0.0
    s_dl = 0.0
    s_dl2 = 0.0
    s_u = 0.0
    s_u2 = 0.0
    s_p = 0.0
    s_len = 0.0
    s_mx = 0.0
    s_my = 0.0
    for i in range(npair):
        a = d[i]
        b = d[i + 1]
        s_d += a
        e = abs(a - b)
        dl[i] = e
        s_dl += e
        s_dl2 += e * e
        hi = max(a, b)
        q = min(a, b) / hi if hi > 0.0 else 1.0
        rho[i] = q
        u = 1.0 - q  # var(ρ) = var(1 − ρ); 1 − ρ has no cancellation when ρ ≈ 1
        s_u += u
        s_u2 += u * u
        p = a * b
        s_p += p
        s_len += np.sqrt(e * e + chord2 * p)
        s_mx += p * (x[i] + x[i + 1])
        s_my += p * (y[i] + y[i + 1])
    if not cyclic:
        s_d += d[m - 1]  # the last beam has no right-hand neighbour on an arc

    k = 0
    dl_mean = s_dl / fp
    out[k] = dl_mean
    out[k + 1] = np.sqrt(max(s_dl2 / fp - dl_mean * dl_mean, 0.0))
    k += 2
    for t in range(clip_th.shape[0]):
        th = clip_th[t]
        s1 = 0.0
        s2 = 0.0
        for i in range(npair):
            e = abs(min(d[i], th) - min(d[i + 1], th))
            s1 += e
            s2 += e * e
        mu = s1 / fp
        out[k] = mu
        out[k + 1] = np.sqrt(max(s2 / fp - mu * mu, 0.0))
        k += 2

    d_mean = s_d / fm
    s2 = 0.0
    s4 = 0.0
    for i in range(m):
        z = d[i] - d_mean
        z2 = z * z
        s2 += z2
        s4 += z2 * z2
    d_var = s2 / fm
    d_std = np.sqrt(d_var)
    out[k] = d_mean
    out[k + 1] = d_std
    k += 2

    for t in range(gap_th.shape[0]):
        th = gap_th[t]
        c = 0.0
        for i in range(npair):
            c += 1.0 if dl[i] > th else 0.0
        out[k] = c
        k += 1

    u_mean = s_u / fp
    out[k] = 1.0 - u_mean
    out[k + 1] = np.sqrt(max(s_u2 / fp - u_mean * u_mean, 0.0))
    if d_max > 0.0:
        out[k + 2] = d_mean / d_max
        out[k + 3] = d_std / d_max
    else:
        out[k + 2] = 1.0
        out[k + 3] = 0.0
    k += 4

    for t in range(taus.shape[0]):
        tau = taus[t]
        c = 0.0
        for i in range(npair):
            c += 1.0 if rho[i] < tau else 0.0
        out[k] = c
        k += 1

    if d_std > _SIGMA_EPS * d_mean:
        out[k] = (s4 / fm) / (d_var * d_var) - 3.0
    else:
        out[k] = 0.0
    k += 1

    # Two deepest local minima (linear pass, no sort).
    dist, ang = _two_deepest_minima(d, m, alpha, cyclic, mpos, mval)
    out[k] = dist
    out[k + 1] = ang
    k += 2

    # Polygon: area and perimeter straight from the beam lengths (exactly rotation invariant).
    area = 0.5 * sin_a * s_p
    perim = s_len if cyclic else s_len + d[0] + d[m - 1]  # an arc's polygon returns via the origin
    out[k] = area
    out[k + 1] = perim
    out[k + 2] = area / perim if perim > 0.0 else 0.0
    out[k + 3] = perim * perim / area if area > 0.0 else 0.0
    out[k + 4] = 4.0 * np.pi * area / (perim * perim) if perim > 0.0 else 0.0
    k += 5

    degenerate = not (area > _AREA_EPS * d_max * d_max)
    if degenerate:
        cx = 0.0
        cy = 0.0
    else:
        # Area centroid: the fan of triangles (0, p_i, p_{i+1}), each of area ½ sin α d_i d_j.
        cx = (sin_a / 6.0) * s_mx / area
        cy = (sin_a / 6.0) * s_my / area
    inv = 1.0 / d_max if d_max > 0.0 else 0.0

    # Pass 2: vertices relative to the centroid, scaled by 1 / max d.
    nedge = m if cyclic else m + 1  # polygon edges (an arc's polygon also has the origin)
    for i in range(nedge + 1):
        x[i] = (x[i] - cx) * inv
        y[i] = (y[i] - cy) * inv
    s_r = 0.0
    for i in range(m):
        v = np.sqrt(x[i] * x[i] + y[i] * y[i])
        r[i] = v
        s_r += v
    r_max = _max_of(r, m)
    r_mean = s_r / fm
    s2 = 0.0
    for i in range(m):
        z = r[i] - r_mean
        s2 += z * z
    r_std = np.sqrt(s2 / fm)
    out[k] = r_mean * d_max
    out[k + 1] = r_std * d_max
    if r_max > 0.0:
        out[k + 2] = r_mean / r_max
        out[k + 3] = r_std / r_max
    else:
        out[k + 2] = 1.0
        out[k + 3] = 0.0
    k += 4

    if degenerate:
        out[k] = 0.0
        out[k + 1] = 0.0
        out[k + 2] = 1.0
        for j in range(3, 12):
            out[k + j] = 0.0
        return nbad

    # Exact central moments up to order 3 by Green's theorem (scaled frame).
    a00 = 0.0
    a20 = 0.0
    a02 = 0.0
    a11 = 0.0
    a30 = 0.0
    a03 = 0.0
    a21 = 0.0
    a12 = 0.0
    for i in range(nedge):
        xi = x[i]
        yi = y[i]
        xj = x[i + 1]
        yj = y[i + 1]
        c = xi * yj - xj * yi
        a00 += c
        a20 += (xi * xi + xi * xj + xj * xj) * c
        a02 += (yi * yi + yi * yj + yj * yj) * c
        a11 += (xi * yj + 2.0 * (xi * yi + xj * yj) + xj * yi) * c
        a30 += (xi + xj) * (xi * xi + xj * xj) * c
        a03 += (yi + yj) * (yi * yi + yj * yj) * c
        a21 += (xi * xi * (3.0 * yi + yj) + 2.0 * xi * xj * (yi + yj) + xj * xj * (yi + 3.0 * yj)) * c
        a12 += (yi * yi * (3.0 * xi + xj) + 2.0 * yi * yj * (xi + xj) + yj * yj * (xi + 3.0 * xj)) * c
    u00 = a00 / 2.0
    u20 = a20 / 12.0
    u02 = a02 / 12.0
    u11 = a11 / 24.0
    u30 = a30 / 20.0
    u03 = a03 / 20.0
    u21 = a21 / 60.0
    u12 = a12 / 60.0

    tr = u20 + u02
    du = u20 - u02
    dif = np.sqrt(du * du + 4.0 * u11 * u11)
    lam1 = 0.5 * (tr + dif)
    lam2 = max(0.5 * (tr - dif), 0.0)
    major = 4.0 * np.sqrt(lam1 / u00)
    minor = 4.0 * np.sqrt(lam2 / u00)
    out[k] = major * d_max
    out[k + 1] = minor * d_max
    if minor * AXIS_RATIO_CAP > major:
        out[k + 2] = major / minor
    elif major > 0.0:
        out[k + 2] = AXIS_RATIO_CAP
    else:
        out[k + 2] = 1.0
    k += 3

    # Normalised central moments η_pq = μ_pq / μ00^(1 + (p+q)/2).
    n2 = 1.0 / (u00 * u00)
    n3 = n2 / np.sqrt(u00)
    e20 = u20 * n2
    e02 = u02 * n2
    e11 = u11 * n2
    e30 = u30 * n3
    e03 = u03 * n3
    e21 = u21 * n3
    e12 = u12 * n3
    t1 = e30 + e12
    t2 = e21 + e03
    q1 = e30 - 3.0 * e12
    q2 = 3.0 * e21 - e03
    out[k] = e20 + e02
    de = e20 - e02
    out[k + 1] = de * de + 4.0 * e11 * e11
    out[k + 2] = q1 * q1 + q2 * q2
    out[k + 3] = t1 * t1 + t2 * t2
    out[k + 4] = q1 * t1 * (t1 * t1 - 3.0 * t2 * t2) + q2 * t2 * (3.0 * t1 * t1 - t2 * t2)
    out[k + 5] = (e20 - e02) * (t1 * t1 - t2 * t2) + 4.0 * e11 * t1 * t2
    out[k + 6] = abs(q2 * t1 * (t1 * t1 - 3.0 * t2 * t2) - q1 * t2 * (3.0 * t1 * t1 - t2 * t2))
    k += 7

    out[k] = u00 / tr * inv * inv if tr > 0.0 else 0.0
    out[k + 1] = dif / tr if tr > 0.0 else 0.0
    return nbad


@njit(inner=True, **_KERNEL_OPTS)
def _two_deepest_minima(d, m, alpha, cyclic, mpos, mval):
    """(distance m, angle °) between the two deepest local minima of ``d[:m]``.

    ``cyclic`` (a 360° scan, ``d[m] == d[0]``): the scan wraps, and separations are kept in
    half-beam units (``2j + L − 1`` for a run ``j … j+L−1``) so that they are exact integers.
    Otherwise (an arc of beams ``alpha`` apart) nothing wraps: a minimum needs a strictly longer
    beam on both sides, so a run that touches either end of the arc is not one, and angles
    between directions are geometric (``min(s, 360° − s)`` for a separation ``s`` along the
    arc). Ties follow the rules of the module docstring, "closest" meaning the smallest angle.
    """
    n_min = 0
    if cyclic:
        # A minimum run j … j+L−1 starts where the scan steps down and does not step down
        # again; a constant scan has no such place. d[m] == d[0].
        n_cand = 0
        if d[m - 1] > d[0] and d[1] >= d[0]:
            mpos[0] = 0
            n_cand = 1
        for i in range(1, m):
            a = d[i]
            mpos[n_cand] = i  # branch-free compaction: minima are unpredictable
            n_cand += (d[i - 1] > a) & (d[i + 1] >= a)
        # Keep the candidates whose plateau ends by stepping up (in place, order kept:
        # positions increase along the scan, the last may pass 2M when its run wraps).
        for t in range(n_cand):
            j = mpos[t]
            v = d[j]
            run = 1
            nxt = j + 1 if j + 1 < m else 0
            while d[nxt] == v:  # stops at the latest at j − 1, which is longer
                run += 1
                nxt = nxt + 1 if nxt + 1 < m else 0
            if d[nxt] > v:
                mpos[n_min] = 2 * j + run - 1
                mval[n_min] = v
                n_min += 1
    else:
        i = 1
        while i < m - 1:
            v = d[i]
            if d[i - 1] > v:
                run = 1
                nxt = i + 1
                while nxt < m and d[nxt] == v:
                    run += 1
                    nxt += 1
                if nxt < m and d[nxt] > v:
                    mpos[n_min] = 2 * i + run - 1
                    mval[n_min] = v
                    n_min += 1
                i = nxt
            else:
                i += 1
    if n_min < 2:
        return 0.0, 0.0

    # Separations: integers in half-beam units on a circle of m2 (cyclic), else radians on one
    # of two_pi (``half`` radians per half-beam unit).
    m2 = 2 * m
    circle = float(m2) if cyclic else 2.0 * np.pi
    half = 1.0 if cyclic else 0.5 * alpha
    v1 = mval[0]
    for t in range(1, n_min):
        v1 = min(v1, mval[t])
    # Ties at the deepest length: on a circle the closest pair is a pair of neighbours in
    # walk order, or the first and the last one.
    n1 = 0
    first = 0
    last = 0
    best = circle
    for t in range(n_min):
        if mval[t] == v1:
            if n1 == 0:
                first = mpos[t]
            else:
                s = (mpos[t] - last) * half
                best = min(best, min(s, circle - s))
            last = mpos[t]
            n1 += 1
    if n1 >= 2:
        s = (last - first) * half
        best = min(best, min(s, circle - s))
        va = v1
        vb = v1
    else:
        vb = np.inf
        for t in range(n_min):
            if mval[t] > v1:
                vb = min(vb, mval[t])
        best = circle
        for t in range(n_min):
            if mval[t] == vb:
                g = abs(mpos[t] - first)
                s = (g % m2 if cyclic else g) * half
                best = min(best, min(s, circle - s))
        va = v1
    ang = np.pi * best / m if cyclic else best  # radians
    s = np.sin(0.5 * ang)
    dv = va - vb
    dist = np.sqrt(dv * dv + 4.0 * va * vb * s * s)
    return dist, (best * 180.0 / m if cyclic else best * 180.0 / np.pi)


@njit(nogil=True, **_KERNEL_OPTS)
def _features_rows(ranges, cos_t, sin_t, max_range, alpha, cyclic, clip_th, gap_th, taus, out, bad, work, iwork,
                   lo, hi):
    """Rows ``lo:hi`` of ``out`` from those of ``ranges``; ``bad[n]`` counts NaN/negative beams.

    Serial, without the GIL: :func:`compute_features` hands chunks of rows to threads (a
    ``parallel=True`` kernel computes the same but compiles several times slower).
    ``work`` ((7, M + 2) float64) and ``iwork`` ((M,) int64) are the chunk's scratch space,
    reused for every scan in it (allocated by the caller: an ``np.empty`` in a kernel is one
    more function for numba to compile).
    """
    d = work[0]
    x = work[1]
    y = work[2]
    dl = work[3]
    rho = work[4]
    r = work[5]
    mpos = iwork
    mval = work[6]
    for s in range(lo, hi):
        bad[s] = _scan_features(
            ranges[s], cos_t, sin_t, max_range, alpha, cyclic, clip_th, gap_th, taus, out[s], d, x, y, dl, rho,
            r, mpos, mval
        )


# --------------------------------------------------------------------------- public


@functools.lru_cache(maxsize=8)
def _beam_trig(n_beams: int, fov_deg: float = 360.0) -> tuple[np.ndarray, np.ndarray]:
    if fov_deg >= 360.0:
        theta = 2.0 * np.pi * np.arange(n_beams) / n_beams
    else:  # only relative directions matter (every feature is rotation invariant)
        theta = np.arange(n_beams) * _arc_step(n_beams, fov_deg)
    return np.cos(theta), np.sin(theta)


def _arc_step(n_beams: int, fov_deg: float) -> float:
    """Radians between neighbouring beams of an arc scan (both ends are beams)."""
    return math.radians(fov_deg) / (n_beams - 1)


def compute_features(
    ranges: np.ndarray,
    *,
    spec: FeatureSpec,
    dtype: Any = np.float32,
    n_chunks: int | None = None,
) -> np.ndarray:
    """Feature matrix of a block of scans (DESIGN §3, paper Table 1.1).

    Parameters
    ----------
    ranges : (N, M) array_like of float
        Beam lengths in metres, beam ``k`` at angle ``2πk/M`` counter-clockwise from +x;
        ``M`` must equal ``spec.n_beams``. Beams longer than ``spec.max_range_m`` (or
        ``+inf``) count as ``max_range_m``. Not modified.
    spec : FeatureSpec
        Which features, and the scan settings they assume.
    dtype : {numpy.float32, numpy.float64}
        Output type. Everything is computed in float64; float32 (the default) is plenty
        for boosting and halves the memory.
    n_chunks : int, optional
        Work units, handed to the threads one at a time (default 16 per numba thread,
        so a thread slowed by another process takes fewer). The result does not
        depend on it; rows are computed independently, so blocks of scans can be
        streamed through this function one at a time.

    Returns
    -------
    (N, F) ndarray of ``dtype``
        Column ``j`` is feature ``spec.names[j]``; lengths in m, areas in m², angles in
        degrees, ``compactness`` in 1/m², counts and ratios unitless.

    Raises
    ------
    ModelError
        If the scans have another number of beams than ``spec.n_beams``.
    ValueError
        If ``ranges`` is not 2-D or holds NaN or negative lengths.
    """
    if not isinstance(spec, FeatureSpec):
        raise TypeError(f"spec must be a FeatureSpec, found {type(spec).__name__}")
    dtype = np.dtype(dtype)
    if dtype not in (np.dtype(np.float32), np.dtype(np.float64)):
        raise ValueError(f"dtype must be float32 or float64, found {dtype}")
    arr = np.asarray(ranges)
    if arr.ndim != 2:
        raise ValueError(f"ranges must be a 2-D (scans, beams) array, found shape {arr.shape}")
    if arr.shape[1] != spec.n_beams:
        raise ModelError(
            f"scans have {arr.shape[1]} beams but the feature settings expect n_beams={spec.n_beams}"
        )
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    n = arr.shape[0]
    out = np.empty((n, spec.n_features), dtype=dtype)
    if n == 0:
        return out
    if n_chunks is None:
        n_chunks = 16 * num_threads()
    n_chunks = int(max(1, min(int(n_chunks), n)))
    cos_t, sin_t = _beam_trig(spec.n_beams, spec.fov_deg)
    cyclic = spec.fov_deg >= 360.0
    alpha = 2.0 * np.pi / float(spec.n_beams) if cyclic else _arc_step(spec.n_beams, spec.fov_deg)
    bad = np.zeros(n, dtype=np.int64)
    args = (arr, cos_t, sin_t, float(spec.max_range_m), float(alpha), bool(cyclic),
            np.asarray(spec.clip_thresholds_m, dtype=np.float64), np.asarray(spec.gap_thresholds_m, dtype=np.float64),
            np.asarray(spec.relative_gap_taus, dtype=np.float64), out, bad)
    # chunks handed out one at a time (load balance on a shared machine; rows independent)
    size = (n + n_chunks - 1) // n_chunks
    m = arr.shape[1]
    run_chunks(lambda lo, hi: _features_rows(*args, np.empty((7, m + 2)), np.empty(m, np.int64), lo, hi), n, size)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise ValueError(f"ranges: scan {first} has {int(bad[first])} NaN or negative beam length(s)")
    return out
