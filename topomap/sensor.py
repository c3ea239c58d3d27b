"""The laser a model serves: field of view, beam layout, range and realism (DESIGN §9).

One :class:`Sensor` is shared by training (which simulates it), ``track`` (which reads
recorded scans onto its beams) and the model file (which records it, so that a model refuses
scans of another sensor).

Geometry. Beam ``k`` of ``n_beams`` points at ``start_deg + k · step_deg`` from the robot's
heading, counter-clockwise (``beam_order: ccw``) or clockwise (``cw``, beams listed from the
left end). A 360° sensor has ``360 / step_deg`` beams starting along the heading (beam 0 at
0°), like the simulated scans of ``build``; a sensor with a smaller field of view has a beam at
each end of its arc, ``fov_deg / step_deg + 1`` beams from ``−fov_deg / 2`` (a front laser
centred on the heading): 181 beams at 1° for a 180° front laser. The step must divide 360°
and the field of view, so that a partial scan is an exact sector of a simulated 360° scan
with ``360 / step_deg`` beams (:meth:`Sensor.sector`).

Realism (what training adds to the exact simulated ranges, in this order, each beam
independently; :meth:`Sensor.degrade`):

* short returns: with probability ``short_return_prob`` a beam is stopped early by a person
  or clutter, at a distance drawn from an exponential law of mean ``short_return_mean_m``
  truncated to the true range (the "short" component of the beam model of Thrun, Burgard and
  Fox, *Probabilistic Robotics*, §6.3);
* range noise: Gaussian, standard deviation ``range_noise_m``, ranges clipped to
  ``[0, max_range_m]``;
* dropouts: with probability ``dropout_prob`` a beam has no return (glass, black or
  grazing surfaces). It is then read the way ``track`` reads a recorded no-return
  (``no_return``, the setting ``track.no_return``): as its valid neighbours interpolated along
  the scan (``interpolate``), or as ``max_range_m`` (``max_range``), which is what real lasers
  and CARMEN logs write for "no return". Training thus sees what ``track`` will feed the model.

Only the geometry decides whether a model serves a scan (:meth:`Sensor.check_serves`); the
realism is recorded with the model so that one can see what it was trained for.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Mapping

import numpy as np

from topomap.errors import ConfigError, ModelError

__all__ = ["Sensor", "recorded_scans", "sensor_from_config"]

#: Angles closer than this (degrees) are the same angle.
_ANGLE_EPS = 1e-6
_ORDERS = ("ccw", "cw")
_GEOMETRY = ("fov_deg", "step_deg", "max_range_m", "beam_order")
_REALISM = ("range_noise_m", "dropout_prob", "short_return_prob", "short_return_mean_m")


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"sensor: {name} must be a number, found {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"sensor: {name} must be finite, found {value!r}")
    return v


def _whole(x: float) -> int | None:
    """``round(x)`` when x is a whole number (to rounding), else None."""
    n = round(x)
    return int(n) if abs(x - n) < 1e-6 else None


@dataclass(frozen=True)
class Sensor:
    """A 2-D laser: geometry (what a model is made for) and realism (what training adds).

    Parameters
    ----------
    fov_deg : float
        Field of view in degrees, (0, 360]; 360 = all round.
    step_deg : float
        Angle between neighbouring beams (degrees); must divide 360 and ``fov_deg``.
    max_range_m : float
        Longest range the features use (metres); longer readings and "no return" count as
        this long.
    beam_order : {"ccw", "cw"}
        Order of the beams in a recorded scan.
    range_noise_m : float
        Standard deviation of Gaussian range noise (metres), >= 0.
    dropout_prob : float
        Probability that a beam has no return, in [0, 1].
    short_return_prob : float
        Probability that a beam is stopped early by people or clutter, in [0, 1].
    short_return_mean_m : float
        Mean (metres) of the exponential distance of a short return, > 0.

    Raises
    ------
    ConfigError
        If a value is out of range (the message names it).
    """

    fov_deg: float = 360.0
    step_deg: float = 1.0
    max_range_m: float = 30.0
    beam_order: str = "ccw"
    range_noise_m: float = 0.0
    dropout_prob: float = 0.0
    short_return_prob: float = 0.0
    short_return_mean_m: float = 1.0

    def __post_init__(self) -> None:
        fov = _number("fov_deg", self.fov_deg)
        step = _number("step_deg", self.step_deg)
        if not 0.0 < fov <= 360.0 + _ANGLE_EPS:
            raise ConfigError(f"sensor: fov_deg must be in (0, 360], found {self.fov_deg!r}")
        fov = min(fov, 360.0)
        if not 0.0 < step <= 45.0:
            raise ConfigError(f"sensor: step_deg must be in (0, 45], found {self.step_deg!r}")
        if _whole(360.0 / step) is None:
            raise ConfigError(f"sensor: step_deg must divide 360°, found {self.step_deg!r}")
        if fov < 360.0 and (_whole(fov / step) is None or fov / step < 7):
            raise ConfigError(
                f"sensor: fov_deg {fov:g} must be a whole number (>= 7) of steps of {step:g}°"
            )
        object.__setattr__(self, "fov_deg", fov)
        object.__setattr__(self, "step_deg", step)
        mr = _number("max_range_m", self.max_range_m)
        if mr <= 0:
            raise ConfigError(f"sensor: max_range_m must be > 0, found {self.max_range_m!r}")
        object.__setattr__(self, "max_range_m", mr)
        if self.beam_order not in _ORDERS:
            raise ConfigError(f"sensor: beam_order must be ccw or cw, found {self.beam_order!r}")
        for name in _REALISM:
            v = _number(name, getattr(self, name))
            if v < 0 or (name.endswith("_prob") and v > 1):
                bound = "in [0, 1]" if name.endswith("_prob") else ">= 0"
                raise ConfigError(f"sensor: {name} must be {bound}, found {getattr(self, name)!r}")
            if name == "short_return_mean_m" and v <= 0:
                raise ConfigError(f"sensor: short_return_mean_m must be > 0, found {v!r}")
            object.__setattr__(self, name, v)

    # ------------------------------------------------------------------ geometry

    @property
    def full(self) -> bool:
        """True for a 360° sensor (the beams go all round)."""
        return self.fov_deg >= 360.0

    @property
    def n_cast(self) -> int:
        """Beams of the simulated 360° scan this sensor's scans are cut from (360/step)."""
        return int(_whole(360.0 / self.step_deg))

    @property
    def n_beams(self) -> int:
        """Beams per scan of this sensor."""
        return self.n_cast if self.full else int(_whole(self.fov_deg / self.step_deg)) + 1

    @property
    def start_deg(self) -> float:
        """Direction of the first beam from the heading, counter-clockwise (degrees)."""
        if self.full:
            return 0.0
        return -0.5 * self.fov_deg if self.beam_order == "ccw" else 0.5 * self.fov_deg

    def angles_deg(self) -> np.ndarray:
        """(n_beams,) float64: direction of each beam from the heading, counter-clockwise."""
        sign = 1.0 if self.beam_order == "ccw" else -1.0
        return self.start_deg + sign * self.step_deg * np.arange(self.n_beams)

    def geometry(self) -> "Sensor":
        """The same sensor without realism (what compatibility is decided on)."""
        return Sensor(**{k: getattr(self, k) for k in _GEOMETRY})

    def describe(self) -> str:
        """One line for messages: ``180° front laser, 181 beams at 1°, max range 30 m``."""
        kind = "360° scanner" if self.full else f"{self.fov_deg:g}° front laser"
        order = "" if self.beam_order == "ccw" else ", clockwise"
        return f"{kind}, {self.n_beams} beams at {self.step_deg:g}°{order}, max range {self.max_range_m:g} m"

    def same_geometry(self, other: "Sensor") -> bool:
        return (math.isclose(self.fov_deg, other.fov_deg, abs_tol=_ANGLE_EPS)
                and math.isclose(self.step_deg, other.step_deg, abs_tol=_ANGLE_EPS)
                and math.isclose(self.max_range_m, other.max_range_m, rel_tol=1e-9)
                and self.beam_order == other.beam_order)

    def check_serves(self, other: "Sensor", *, mine: str, theirs: str) -> None:
        """Refuse scans of another sensor: raise ModelError naming both.

        ``mine`` names the model (``"model m.json"``), ``theirs`` where ``other`` came from
        (``"the settings"``, a log file).
        """
        if not self.same_geometry(other):
            raise ModelError(
                f"{mine} was made for a {self.describe()}, but {theirs} describe a {other.describe()}; "
                "use a model made for that sensor (topomap train with its sensor settings)"
            )

    # ------------------------------------------------------------------ simulation

    def sector(self, ranges360: np.ndarray, heading_beam: np.ndarray) -> np.ndarray:
        """This sensor's scans cut exactly from simulated 360° scans.

        Parameters
        ----------
        ranges360 : (N, n_cast) ndarray
            Simulated scans, beam j at ``j · step_deg`` counter-clockwise from +x.
        heading_beam : (N,) ndarray of int
            Heading of each scan as a beam index of ``ranges360`` (heading ``h · step_deg``).

        Returns
        -------
        (N, n_beams) ndarray of float64
            Beam k of scan n is beam ``heading + start + k`` (``ccw``; ``cw`` goes the other
            way) of ``ranges360[n]``, indices modulo ``n_cast``: the same rays, not
            interpolated.
        """
        r = np.asarray(ranges360, dtype=np.float64)
        if r.ndim != 2 or r.shape[1] != self.n_cast:
            raise ValueError(f"sensor: ranges360 must be (N, {self.n_cast}), found {r.shape}")
        h = np.asarray(heading_beam, dtype=np.int64).reshape(-1, 1)
        start = int(round(self.start_deg / self.step_deg))
        sign = 1 if self.beam_order == "ccw" else -1
        idx = (h + start + sign * np.arange(self.n_beams)) % self.n_cast
        return np.take_along_axis(r, idx, axis=1)

    @property
    def realistic(self) -> bool:
        """True when any realism setting is not zero."""
        return self.range_noise_m > 0 or self.dropout_prob > 0 or self.short_return_prob > 0

    def degrade(self, ranges: np.ndarray, rng: np.random.Generator, *, no_return: str = "max_range") -> np.ndarray:
        """Short returns, range noise and dropouts on exact ranges (module docstring).

        Parameters
        ----------
        ranges : (N, M) ndarray of float
            Exact ranges in metres, at most ``max_range_m``. Not modified.
        rng : numpy.random.Generator
        no_return : {"max_range", "interpolate"}, keyword-only
            How a dropout is read, as :meth:`read_scans` reads a recorded no-return: as
            ``max_range_m``, or the linear interpolation (in beam index) of the nearest beams
            of the same scan that returned (the nearest one at an end).

        Returns
        -------
        (N, M) ndarray of float64
            In ``[0, max_range_m]``.
        """
        out = np.array(ranges, dtype=np.float64)
        if self.short_return_prob > 0:
            hit = rng.random(out.shape) < self.short_return_prob
            u = rng.random(int(hit.sum()))
            d = out[hit]
            mu = self.short_return_mean_m
            # inverse CDF of Exp(mean mu) truncated to [0, d]
            out[hit] = -mu * np.log1p(-u * -np.expm1(-d / mu))
        if self.range_noise_m > 0:
            out += rng.normal(0.0, self.range_noise_m, size=out.shape)
        np.clip(out, 0.0, self.max_range_m, out=out)
        if self.dropout_prob > 0:
            drop = rng.random(out.shape) < self.dropout_prob
            if no_return == "interpolate":
                if drop.any():
                    out = _interpolate_invalid(out, ~drop, self.max_range_m)
            elif no_return == "max_range":
                out[drop] = self.max_range_m
            else:
                raise ValueError(f"degrade: no_return must be interpolate or max_range, found {no_return!r}")
        return out

    def simulate(self, ranges360: np.ndarray, rng: np.random.Generator, *, no_return: str = "max_range") -> np.ndarray:
        """Scans of this sensor at random headings from exact simulated 360° scans, degraded.

        A 360° sensor keeps its scans as they are (the features do not depend on the
        heading); a partial one takes the sector at a heading drawn uniformly from the
        ``n_cast`` beam directions for each scan. Then :meth:`degrade` (``no_return`` there).
        """
        r = np.asarray(ranges360, dtype=np.float64)
        if not self.full:
            r = self.sector(r, rng.integers(0, self.n_cast, size=r.shape[0]))
        return self.degrade(r, rng, no_return=no_return) if self.realistic else np.array(r)

    def cast(self, blocking: np.ndarray, rows: np.ndarray, cols: np.ndarray, heading_rad: np.ndarray, *,
             resolution: float) -> np.ndarray:
        """Exact scans of this sensor cast in a map from cell centres at the given headings.

        The heading is rounded to the nearest multiple of ``step_deg`` (the scan is an exact
        sector of the simulated 360° scan, :meth:`sector`). ``rows, cols`` must be free cells.

        Returns
        -------
        (N, n_beams) ndarray of float64
            Metres, beam k along ``heading + angles_deg()[k]``.
        """
        from topomap.raycast import cast_scans

        full = cast_scans(blocking, rows, cols, resolution=resolution, n_beams=self.n_cast,
                          max_range=self.max_range_m)
        step = math.radians(self.step_deg)
        h = np.rint(np.asarray(heading_rad, dtype=np.float64) / step).astype(np.int64) % self.n_cast
        return self.sector(full, h)

    def read_scans(self, ranges: np.ndarray, *, start_rad: float, step_rad: float,
                   no_return_m: float, with_exact: bool = False, no_return: str = "max_range"):
        """Recorded scans of one beam layout onto this sensor's beams.

        Each of this sensor's beams takes the recorded beam nearest in direction, if one lies
        within ``max(step_deg, the recorded step)`` of it (so a 180-beam 1° log from −90° to
        +89° serves a 181-beam 180° sensor: its +90° beam reads the +89° one; a 0.5° log is
        taken every other beam). Readings that are not finite, ≤ 0 or ≥ ``no_return_m`` (the
        laser's "no return") read as this sensor's ``max_range_m``, longer ones are cut there.

        Parameters
        ----------
        ranges : (N, n) array_like
            Metres; beam i at ``start_rad + i · step_rad`` counter-clockwise from the laser's
            heading.
        start_rad, step_rad : float
            The recorded layout (``step_rad`` > 0).
        no_return_m : float
            The laser's maximum range: readings at or above it are "no return".
        no_return : {"max_range", "interpolate"}
            What a no-return reading becomes: ``max_range_m``, or the linear interpolation (in
            beam index) of the nearest valid readings either side on the same scan (the
            nearest one at an end; ``max_range_m`` when no reading of the scan is valid).

        Returns
        -------
        scans : (N, n_beams) ndarray of float64
            This sensor's beams; beams without a recorded one hold ``max_range_m`` (they
            must be filled, e.g. by :meth:`cast`, or refused: see ``covered``).
        covered : (n_beams,) ndarray of bool
            Which of this sensor's beams have a recorded beam.
        exact : (n_beams,) ndarray of bool
            Only with ``with_exact``: the beams whose recorded beam lies within half that
            tolerance (the others are better cast in a map, when there is one).
        """
        r = np.atleast_2d(np.asarray(ranges, dtype=np.float64))
        n = r.shape[1]
        if not (step_rad > 0 and n >= 1):
            raise ValueError("read_scans: need at least one beam and a positive step")
        valid = np.isfinite(r) & (r > 0) & (r < no_return_m)
        if no_return == "interpolate" and not valid.all():
            r = _interpolate_invalid(r, valid, self.max_range_m)
        elif no_return not in ("interpolate", "max_range"):
            raise ValueError(f"read_scans: no_return must be interpolate or max_range, found {no_return!r}")
        else:
            r = np.where(valid, r, self.max_range_m)
        np.minimum(r, self.max_range_m, out=r)
        two_pi = 2.0 * math.pi
        want = np.radians(self.angles_deg())
        rel = np.mod(want - start_rad, two_pi)  # [0, 2π) from the first recorded beam
        idx = np.rint(rel / step_rad).astype(np.int64)
        # just below 2π is just before the first beam; past the last beam wraps for 360° logs
        idx = np.where(idx >= n, np.where(two_pi - rel < rel - (n - 1) * step_rad, 0, n - 1), idx)
        gap = np.abs(rel - idx * step_rad)
        gap = np.minimum(gap, two_pi - gap)
        tol = max(math.radians(self.step_deg), step_rad)
        covered = gap <= tol + 1e-9
        out = np.full((r.shape[0], self.n_beams), self.max_range_m)
        out[:, covered] = r[:, idx[covered]]
        if with_exact:
            return out, covered, gap <= 0.5 * tol + 1e-9
        return out, covered

    # ------------------------------------------------------------------ file

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON: the settings and, for a reader, ``n_beams`` and ``description``."""
        return {**asdict(self), "n_beams": self.n_beams, "description": self.describe()}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, where: str) -> "Sensor":
        """Rebuild a sensor from :meth:`to_dict` output, validating it (ModelError)."""
        if not isinstance(d, Mapping):
            raise ModelError(f"{where}: sensor must be an object")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names - {"n_beams", "description"})
        if unknown:
            raise ModelError(f"{where}: sensor: unknown setting(s) {', '.join(unknown)}")
        missing = [k for k in _GEOMETRY if k not in d]
        if missing:
            raise ModelError(f"{where}: sensor: setting(s) missing: {', '.join(missing)}")
        try:
            s = cls(**{k: d[k] for k in names if k in d})
        except ConfigError as exc:
            raise ModelError(f"{where}: {exc}") from None
        if "n_beams" in d and d["n_beams"] != s.n_beams:
            raise ModelError(f"{where}: sensor: n_beams {d['n_beams']!r} does not match its settings ({s.n_beams})")
        return s

    def with_realism(self, **kw: float) -> "Sensor":
        return replace(self, **kw)


def sensor_from_config(cfg: Any) -> Sensor:
    """The sensor the settings describe.

    Geometry: ``sensor.fov_deg``, ``sensor.beam_order``, the step ``360° / scan.n_beams`` and
    ``scan.max_range_m``. Realism (how training simulates it): ``training.noise_std_m``,
    ``training.dropout_prob``, ``training.short_return_prob``, ``training.short_return_mean_m``.
    """
    t = cfg.training
    return Sensor(
        fov_deg=cfg.sensor.fov_deg,
        step_deg=360.0 / cfg.scan.n_beams,
        max_range_m=cfg.scan.max_range_m,
        beam_order=cfg.sensor.beam_order,
        range_noise_m=t.noise_std_m,
        dropout_prob=t.dropout_prob,
        short_return_prob=t.short_return_prob,
        short_return_mean_m=t.short_return_mean_m,
    )


def _interpolate_invalid(r: np.ndarray, valid: np.ndarray, fallback: float) -> np.ndarray:
    """Invalid entries of each row: linear in the index between the nearest valid ones."""
    n = r.shape[1]
    idx = np.arange(n)
    prev = np.maximum.accumulate(np.where(valid, idx, -1), axis=1)
    nxt = np.minimum.accumulate(np.where(valid, idx, n)[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(r.shape[0])[:, None]
    has_p, has_n = prev >= 0, nxt < n
    rp = np.where(has_p, r[rows, np.clip(prev, 0, n - 1)], 0.0)
    rn = np.where(has_n, r[rows, np.clip(nxt, 0, n - 1)], 0.0)
    span = np.where(has_p & has_n, np.maximum(nxt - prev, 1), 1)
    w = np.where(has_p & has_n, (idx - prev) / span, 0.0)
    both = rp + w * (rn - rp)
    fill = np.where(has_p & has_n, both, np.where(has_p, rp, np.where(has_n, rn, fallback)))
    return np.where(valid, r, fill)


def _nearest_free(free: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each cell, or the nearest free cell where it is not free (a pose on a wall pixel)."""
    ok = free[rows, cols]
    if ok.all():
        return rows, cols
    from scipy.ndimage import distance_transform_edt

    _, (ir, ic) = distance_transform_edt(~free, return_indices=True)
    r = np.where(ok, rows, ir[rows, cols])
    c = np.where(ok, cols, ic[rows, cols])
    return r, c


def recorded_scans(log, sensor: Sensor, *, grid=None, complete: bool = False,
                   unknown_blocks: bool = True, no_return: str = "interpolate") -> tuple[np.ndarray, float]:
    """Recorded laser scans onto a model's sensor, optionally completed from the map.

    Parameters
    ----------
    log : topomap.logs.ScanLog
        Scans of one laser layout (``log.layout``: start angle and step in radians,
        counter-clockwise from the laser's heading, its maximum range), ``log.ranges``
        (metres, no return = inf) and laser poses ``log.poses`` (x, y in metres, heading in
        radians, map frame): a CARMEN log or a ROS bag.
    sensor : Sensor
        The model's sensor.
    grid : topomap.grid.Grid, optional
        The map the poses are in; needed with ``complete``.
    complete : bool
        Fill the model's beams the laser did not record (no recorded beam within half a
        step) by ray casting in ``grid`` from the pose (the nearest free cell when the pose is
        not on one) along the heading.
    unknown_blocks : bool
        Unknown cells stop the cast beams (``map.unknown_blocks_beams``).
    no_return : {"interpolate", "max_range"}
        No-return readings (setting ``track.no_return``), see :meth:`Sensor.read_scans`.

    Returns
    -------
    scans : (N, sensor.n_beams) ndarray of float64
    covered : float
        Share of the sensor's beams that the laser recorded (1.0 when every beam was). Below 1
        without ``complete`` the caller must refuse: the missing beams hold ``max_range_m``
        and no feature may see that.
    """
    lay = log.layout
    out, covered, exact = sensor.read_scans(log.ranges, start_rad=lay.start_angle, step_rad=lay.angular_resolution,
                                            no_return_m=lay.max_range, with_exact=True, no_return=no_return)
    missing = ~exact if complete else ~covered
    if complete and missing.any() and len(log):
        if grid is None:
            raise ValueError("recorded_scans: complete needs the map")
        pose = np.asarray(log.poses, dtype=np.float64)
        rows, cols = grid.world_to_cell(pose[:, 0], pose[:, 1])
        inside = grid.contains(rows, cols)
        rows = np.clip(rows, 0, grid.free.shape[0] - 1)
        cols = np.clip(cols, 0, grid.free.shape[1] - 1)
        rows, cols = _nearest_free(grid.free, rows, cols)
        yaw = float(grid.origin[2])  # headings in the map frame; beams are cast in the grid
        cast = sensor.cast(grid.blocking(unknown_blocks=unknown_blocks), rows, cols, pose[:, 2] - yaw,
                           resolution=grid.resolution)
        fill = inside[:, None] & missing[None, :]  # poses off the map keep max range there
        out[fill] = cast[fill]
    return out, float(covered.mean())
