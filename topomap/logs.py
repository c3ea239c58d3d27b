"""Recorded laser data as one stream of scans with poses: CARMEN logs (here) and ROS bags (:mod:`topomap.bags`).

Every reader returns a :class:`ScanLog`: one beam layout (:class:`LaserLayout`) and, per scan,
the ranges, the laser's pose in the map frame, the robot's pose, a timestamp and the line or
message it came from. Arrays, not one object per scan, so that a 5000-scan log costs
milliseconds to hand around; a ScanLog is also a sequence of the old per-scan record
(:class:`LaserReading`: ``len(log)``, ``log[i]``, ``log[a:b]``, ``for r in log``) where that is
handier.

Conventions, the same for every source:

* Beam ``i`` points at ``layout.start_angle + i * layout.angular_resolution`` radians from the
  laser's heading, counter-clockwise (a laser mounted upside down is reversed when read).
* ``ranges`` are metres, float32. "No return" (the sensor saw nothing within its range) is
  ``+inf``: CARMEN writes it as the laser's maximum range (81.91 m, or 50 m in older logs),
  ROS as a value outside ``[range_min, range_max]`` or inf/NaN.
* ``poses[i]`` is the **laser** pose ``(x, y, theta)`` in the map frame: metres, radians
  counter-clockwise from +x. It is where scan ``i`` was taken from and where it points.

CARMEN lines read (https://carmen.sourceforge.net "logger" format; every type found in the
shared Radish logs is parsed and checked, other message types are skipped):

``FLASER n r1..rn x y theta odom_x odom_y odom_theta ipc_timestamp [host logger_timestamp]``
    Front laser. Layout from ``PARAM`` lines where the log has them
    (``laser_front_laser_resolution`` degrees, ``laser_front_laser_fov``,
    ``laser_front_laser_flipped``, ``robot_front_laser_max`` metres,
    ``robot_frontlaser_offset`` metres ahead of the robot); otherwise the documented defaults
    (``../shared/data/logs/README.md``, checked on the data): 180 or 181 readings = 1° steps
    from −90°, 360 or 361 = 0.5° from −90°, 400 or 401 = 0.25° from −50°, any other count spread
    evenly over 180° from −90°; no return at 50 m and beyond. ``x y theta`` is the laser
    pose as CARMEN documents it; where a log stores the robot pose there instead (``x y theta``
    equal to the odometry fields, as the Freiburg 079 logs do), the PARAM laser offset is added.
``ROBOTLASER1 type start fov res max_range accuracy remission_mode n r1..rn m rem1..remm
laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv forward_safety side_safety turn_axis
ipc_timestamp [host logger_timestamp]``
    Laser with its own layout and pose.
``RAWLASER1..4 type start fov res max_range accuracy remission_mode n r1..rn m rem1..remm
ipc_timestamp [host logger_timestamp]``
    Layout but no pose: paired by timestamp with the ``ODOM`` poses (linear interpolation, yaw
    by the shortest angle, within ``max_pose_gap_s``) plus the PARAM laser offset. Odometry
    drifts, so this is only used for a log without ROBOTLASER1/FLASER lines.
``ODOM x y theta tv rv accel ipc_timestamp [host logger_timestamp]``, ``PARAM name value
[...]``, ``NEFF value``, ``SYNC tag``, ``TRUEPOS x y theta odom_x odom_y odom_theta
ipc_timestamp``, ``RLASER`` (rear laser, same fields as FLASER; checked, not used).

A log with several laser line types is one stream of one of them: ROBOTLASER1, else FLASER,
else RAWLASER1 (in the CSAIL log each RAWLASER1 line is the raw twin of a ROBOTLASER1 line).
Choose another with ``laser=``. Gzip-compressed logs (``.gz``) are read transparently.
"""

from __future__ import annotations

import dataclasses
import gzip
import io
import math
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from topomap._jit import njit
from topomap.errors import LogError

__all__ = [
    "LaserLayout",
    "ScanLog",
    "LaserReading",
    "read_carmen",
    "parse_carmen",
    "is_carmen",
    "poses_at",
    "resample_scan",
    "resample_scans",
    "CARMEN_LASERS",
    "recording_kind",
    "read_recording",
]

_DEG = math.pi / 180.0
# CARMEN writes "no return" as the laser's maximum (SICK: 81.91 m against a maximum of 81.92 m,
# so the comparison needs a margin). A reading within this of the maximum or beyond is no return.
_NO_RETURN_MARGIN_M = 0.05
# FLASER lines do not record the maximum range; without a PARAM robot_front_laser_max the
# smaller of the two no-return values in the shared logs (ACES: 50 m; Freiburg: 81.91 m).
_FLASER_DEFAULT_MAX_M = 50.0
CARMEN_LASERS = ("ROBOTLASER1", "FLASER", "RAWLASER1")


# --------------------------------------------------------------------------- records


@dataclass(frozen=True)
class LaserLayout:
    """The beam layout of one laser: which direction each range of a scan measures.

    Attributes
    ----------
    n_beams : int
        Ranges per scan, B.
    start_angle : float
        Radians, direction of beam 0 from the laser's heading, counter-clockwise.
    angular_resolution : float
        Radians between consecutive beams (> 0; beams go counter-clockwise).
    max_range : float
        Metres; the sensor's maximum (readings at or beyond it were stored as no return).
    min_range : float
        Metres; readings below it were stored as no return (ROS ``range_min``).
    fov : float
        Radians, the field of view the source states: ``(n_beams − 1) · angular_resolution``
        unless the log records another value.
    """

    n_beams: int
    start_angle: float
    angular_resolution: float
    max_range: float
    min_range: float = 0.0
    fov: float | None = None

    def __post_init__(self):
        if self.fov is None:
            object.__setattr__(self, "fov", (self.n_beams - 1) * self.angular_resolution)

    def angles(self):
        """(B,) ndarray of float64: beam directions in radians from the laser's heading."""
        return self.start_angle + self.angular_resolution * np.arange(self.n_beams)

    def describe(self):
        """Short text for messages: ``361 beams at 0.5° from -90°``."""
        return (f"{self.n_beams} beams at {math.degrees(self.angular_resolution):.4g}° "
                f"from {math.degrees(self.start_angle):.4g}°")


@dataclass(frozen=True)
class LaserReading:
    """One laser scan (the per-scan view of a :class:`ScanLog`; see :meth:`ScanLog.reading`).

    Attributes
    ----------
    ranges : (n,) ndarray of float64
        Metres, no return = inf; beam i at ``start_angle + i * angular_resolution`` from the
        laser's heading, counter-clockwise.
    start_angle, fov, angular_resolution : float
        Radians.
    max_range : float
        Metres.
    pose : (float, float, float)
        Laser pose x, y (metres), theta (radians) in the map frame: the scan's origin.
    robot_pose : (float, float, float)
        The robot pose stored with the scan (CARMEN: odometry fields).
    line_no : int
        1-based line of the log, or 1-based message number in a bag.
    kind : str
        ``"FLASER"``, ``"ROBOTLASER1"``, ``"RAWLASER1"`` or ``"LaserScan"``.
    timestamp : float
        Seconds.
    """

    ranges: np.ndarray
    start_angle: float
    fov: float
    angular_resolution: float
    max_range: float
    pose: tuple
    robot_pose: tuple
    line_no: int
    kind: str
    timestamp: float


@dataclass(frozen=True, eq=False)
class ScanLog:
    """Scans with poses from one recording: the input of ``topomap track``.

    Attributes
    ----------
    source : str
        The file (or bag) read, for messages.
    kind : str
        Line or message type the scans came from (``"FLASER"``, ``"ROBOTLASER1"``,
        ``"RAWLASER1"``, ``"LaserScan"``).
    layout : LaserLayout
        One layout for every scan.
    ranges : (N, B) ndarray of float32
        Metres; no return = +inf.
    poses : (N, 3) ndarray of float64
        Laser pose x, y (m), theta (rad) in the map frame.
    robot_poses : (N, 3) ndarray of float64
        Robot pose stored with the scan (equal to ``poses`` when the source has only one).
    timestamps : (N,) ndarray of float64
        Seconds (CARMEN ipc timestamp; ROS header stamp).
    ids : (N,) ndarray of int64
        1-based line number (CARMEN) or 1-based message number on the scan topic (bags).
    id_name : str
        ``"line"`` or ``"message"``: what ``ids`` count.
    topic : str or None
        The bag's scan topic.
    pose_source : str
        Where the poses came from (``"FLASER line"``, ``"ODOM"``, a topic, ``"/tf"``).
    """

    source: str
    kind: str
    layout: LaserLayout
    ranges: np.ndarray
    poses: np.ndarray
    robot_poses: np.ndarray
    timestamps: np.ndarray
    ids: np.ndarray
    id_name: str = "line"
    topic: str | None = None
    pose_source: str = ""
    notes: tuple = field(default=())

    def __len__(self):
        return int(self.ranges.shape[0])

    def __getitem__(self, key):
        """``log[i]``: scan i as a :class:`LaserReading`; ``log[a:b]`` (or an index array): a ScanLog of those scans.

        With ``len`` and iteration this makes a ScanLog a sequence of LaserReading, so code
        written for the list :func:`parse_carmen` returns takes a ScanLog as it is.
        """
        if isinstance(key, (int, np.integer)):
            i = int(key)
            if not -len(self) <= i < len(self):
                raise IndexError(f"scan {i} out of range for {len(self)} scans")
            return self.reading(i % len(self))
        return dataclasses.replace(
            self, ranges=self.ranges[key], poses=self.poses[key], robot_poses=self.robot_poses[key],
            timestamps=self.timestamps[key], ids=self.ids[key])

    def __iter__(self):
        return (self.reading(i) for i in range(len(self)))

    def where(self, i):
        """``file:line`` or ``file: message k on /scan`` of scan ``i``, for messages."""
        if self.id_name == "line":
            return f"{self.source}:{int(self.ids[i])}"
        return f"{self.source}: message {int(self.ids[i])} on {self.topic}"

    def reading(self, i):
        """Scan ``i`` as a :class:`LaserReading` (ranges as float64)."""
        lay = self.layout
        return LaserReading(
            ranges=self.ranges[i].astype(np.float64), start_angle=lay.start_angle, fov=lay.fov,
            angular_resolution=lay.angular_resolution, max_range=lay.max_range,
            pose=tuple(float(v) for v in self.poses[i]),
            robot_pose=tuple(float(v) for v in self.robot_poses[i]),
            line_no=int(self.ids[i]), kind=self.kind, timestamp=float(self.timestamps[i]),
        )

    def readings(self):
        """All scans as a list of :class:`LaserReading`."""
        return [self.reading(i) for i in range(len(self))]


# --------------------------------------------------------------------------- helpers


def _no_return(ranges, *, max_range, min_range=0.0, margin=0.0):
    """Ranges with every no-return reading (≤ min_range, ≥ max − margin, not finite) set to inf."""
    r = np.asarray(ranges, dtype=np.float32)
    bad = ~np.isfinite(r) | (r <= min_range) | (r >= max_range - margin)
    return np.where(bad, np.float32(np.inf), r).astype(np.float32, copy=False)


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def poses_at(t, pose_t, pose_xyt, *, max_gap_s):
    """Poses at the times ``t`` from a pose stream: interpolated, or the nearest within a gap.

    A time between two poses each at most ``max_gap_s`` away is interpolated (position linear,
    yaw by the shortest angle); otherwise the nearer pose is taken when it is at most
    ``max_gap_s`` away. Poses are never extrapolated beyond that.

    Parameters
    ----------
    t : (N,) array_like of float
        Seconds.
    pose_t : (M,) array_like of float
        Seconds, any order (sorted stably here).
    pose_xyt : (M, 3) array_like of float
        x, y (m), theta (rad).
    max_gap_s : float

    Returns
    -------
    poses : (N, 3) ndarray of float64
        NaN where no pose is close enough.
    gap : (N,) ndarray of float64
        Seconds from each time to the nearest pose (inf without any pose).
    """
    t = np.asarray(t, dtype=np.float64)
    pt = np.asarray(pose_t, dtype=np.float64)
    pp = np.asarray(pose_xyt, dtype=np.float64).reshape(-1, 3)
    n = len(t)
    out = np.full((n, 3), np.nan)
    if len(pt) == 0:
        return out, np.full(n, np.inf)
    order = np.argsort(pt, kind="stable")
    pt, pp = pt[order], pp[order]
    i1 = np.searchsorted(pt, t, side="left")      # first pose at or after t
    i0 = np.clip(i1 - 1, 0, len(pt) - 1)
    i1c = np.clip(i1, 0, len(pt) - 1)
    has0 = i1 > 0
    has1 = i1 < len(pt)
    d0 = np.where(has0, t - pt[i0], np.inf)
    d1 = np.where(has1, pt[i1c] - t, np.inf)
    gap = np.minimum(d0, d1)
    # A pose exactly at t is taken as it is (no rounding through the interpolation).
    both = (d0 <= max_gap_s) & (d1 <= max_gap_s) & (gap > 0)
    span = pt[i1c] - pt[i0]
    w = np.where(both & (span > 0), (t - pt[i0]) / np.where(span > 0, span, 1.0), 0.0)
    a, b = pp[i0], pp[i1c]
    interp = np.empty((n, 3))
    interp[:, :2] = a[:, :2] + w[:, None] * (b[:, :2] - a[:, :2])
    interp[:, 2] = _wrap(a[:, 2] + w * _wrap(b[:, 2] - a[:, 2]))
    nearest = np.where((d0 <= d1)[:, None], a, b)
    ok = gap <= max_gap_s
    out[ok] = np.where(both[ok, None], interp[ok], nearest[ok])
    return out, gap


def _offset_pose(xyt, forward, side=0.0, angle=0.0):
    """Laser pose of a laser mounted ``forward``/``side`` metres from the robot, turned by ``angle``."""
    x, y, th = xyt[:, 0], xyt[:, 1], xyt[:, 2]
    c, s = np.cos(th), np.sin(th)
    return np.stack([x + forward * c - side * s, y + forward * s + side * c, _wrap(th + angle)], axis=1)


# --------------------------------------------------------------------------- number kernel

@njit(cache=True)
def _is_space(c):
    return c == 32 or c == 9 or c == 13 or c == 11 or c == 12


@njit(cache=True)
def _lower(c):
    return c + 32 if 65 <= c <= 90 else c


@njit(cache=True)
def _parse_token(buf, i, j):
    """Value of the token buf[i:j] and a status: 0 not a number, 1 a number, 2 a number to re-read.

    Numbers are decimals with an optional exponent, nan, inf, infinity (any case), as float()
    reads them without underscores. Status 2: more than 15 significant digits or an exponent
    beyond ±22, outside Clinger's fast path, where one division would not round like float().
    """
    k = i
    neg = False
    if buf[k] == 45 or buf[k] == 43:  # - +
        neg = buf[k] == 45
        k += 1
    if k >= j:
        return 0.0, 0
    # nan / inf / infinity
    c = _lower(buf[k])
    if c == 110 or c == 105:
        n = j - k
        if n == 3 and _lower(buf[k]) == 110 and _lower(buf[k + 1]) == 97 and _lower(buf[k + 2]) == 110:
            return np.nan, 1
        if (n == 3 or n == 8) and c == 105 and _lower(buf[k + 1]) == 110 and _lower(buf[k + 2]) == 102:
            if n == 8 and not (_lower(buf[k + 3]) == 105 and _lower(buf[k + 4]) == 110
                               and _lower(buf[k + 5]) == 105 and _lower(buf[k + 6]) == 116
                               and _lower(buf[k + 7]) == 121):  # "inity"
                return 0.0, 0
            return (-np.inf if neg else np.inf), 1
        return 0.0, 0
    mant = 0
    nd = 0
    exp10 = 0
    digits = 0
    while k < j and 48 <= buf[k] <= 57:
        if nd < 18:
            mant = mant * 10 + (np.int64(buf[k]) - 48)
            if mant:
                nd += 1
        else:
            exp10 += 1
        digits += 1
        k += 1
    if k < j and buf[k] == 46:  # .
        k += 1
        while k < j and 48 <= buf[k] <= 57:
            if nd < 18:
                mant = mant * 10 + (np.int64(buf[k]) - 48)
                exp10 -= 1
                if mant:
                    nd += 1
            digits += 1
            k += 1
    if digits == 0:
        return 0.0, 0
    if k < j and (buf[k] == 101 or buf[k] == 69):  # e E
        k += 1
        eneg = False
        if k < j and (buf[k] == 45 or buf[k] == 43):
            eneg = buf[k] == 45
            k += 1
        if k >= j:
            return 0.0, 0
        e = 0
        while k < j and 48 <= buf[k] <= 57:
            if e < 100000:
                e = e * 10 + (np.int64(buf[k]) - 48)
            k += 1
        exp10 += -e if eneg else e
    if k != j:
        return 0.0, 0
    if mant == 0:
        return (-0.0 if neg else 0.0), 1
    if nd > 15 or exp10 > 22 or exp10 < -22:
        return np.nan, 2
    # mant < 10**16 < 2**53 and an exact power of ten: one correctly rounded operation, as float()
    v = float(mant)
    if exp10 > 0:
        v = v * 10.0 ** exp10
    elif exp10 < 0:
        v = v / 10.0 ** (-exp10)
    return (-v if neg else v), 1


@njit(cache=True)
def _count_numbers(buf, starts, ends):
    """Per line: numeric tokens after the first token, up to the first non-number; and how many need float()."""
    out = np.zeros(len(starts), np.int64)
    slow = np.zeros(len(starts), np.int64)
    for li in range(len(starts)):
        k, e = starts[li], ends[li]
        while k < e and _is_space(buf[k]):
            k += 1
        while k < e and not _is_space(buf[k]):  # the message name
            k += 1
        n = 0
        while True:
            while k < e and _is_space(buf[k]):
                k += 1
            if k >= e:
                break
            t0 = k
            while k < e and not _is_space(buf[k]):
                k += 1
            _v, status = _parse_token(buf, t0, k)
            if status == 0:
                break
            n += 1
            slow[li] += status == 2
        out[li] = n
    return out, slow


@njit(cache=True)
def _fill_numbers(buf, starts, ends, offsets, slow_offsets, out, slow_index, slow_start, slow_end):
    for li in range(len(starts)):
        k, e = starts[li], ends[li]
        while k < e and _is_space(buf[k]):
            k += 1
        while k < e and not _is_space(buf[k]):
            k += 1
        p = offsets[li]
        stop = offsets[li + 1]
        q = slow_offsets[li]
        while p < stop:
            while k < e and _is_space(buf[k]):
                k += 1
            t0 = k
            while k < e and not _is_space(buf[k]):
                k += 1
            v, status = _parse_token(buf, t0, k)
            out[p] = v
            if status == 2:
                slow_index[q] = p
                slow_start[q] = t0
                slow_end[q] = k
                q += 1
            p += 1


def _param_float(path, params, name):
    if name not in params:
        return None
    line_no, value = params[name]
    try:
        v = float(value)
    except ValueError:
        raise LogError(f"{path}:{line_no}: PARAM {name} '{value}' is not a number") from None
    if not math.isfinite(v):
        raise LogError(f"{path}:{line_no}: PARAM {name} must be finite, found {value}")
    return v


def _flaser_layout(path, n, params):
    """FLASER beam layout: PARAM lines where present, else the documented defaults."""
    res_deg = _param_float(path, params, "laser_front_laser_resolution")
    fov_p = _param_float(path, params, "laser_front_laser_fov")
    max_r = _param_float(path, params, "robot_front_laser_max")
    notes = []
    if res_deg is not None:
        if not (0 < res_deg <= 360.0 / max(n - 1, 1) + 1e-9):
            ln = params["laser_front_laser_resolution"][0]
            raise LogError(f"{path}:{ln}: PARAM laser_front_laser_resolution {res_deg:g}° does not fit "
                           f"FLASER lines of {n} readings")
        res = res_deg * _DEG
    elif n in (180, 181):
        res = _DEG
    elif n in (360, 361):
        res = 0.5 * _DEG
    elif n in (400, 401):
        res = 0.25 * _DEG
    else:
        res = math.pi / (n - 1) if n > 1 else math.pi
    if fov_p is not None:
        # CARMEN ini files give degrees (180); newer logs radians (3.14159).
        fov = fov_p if fov_p <= 2 * math.pi + 1e-6 else fov_p * _DEG
        if not (0 < fov <= 2 * math.pi + 1e-6):
            ln = params["laser_front_laser_fov"][0]
            raise LogError(f"{path}:{ln}: PARAM laser_front_laser_fov must be in (0, 360]°, found {fov_p:g}")
        start = -fov / 2
    elif n in (400, 401) and res_deg is None:
        fov, start = 100.0 * _DEG, -50.0 * _DEG
    else:
        fov, start = None, -math.pi / 2
    if max_r is not None and not max_r > 0:
        ln = params["robot_front_laser_max"][0]
        raise LogError(f"{path}:{ln}: PARAM robot_front_laser_max must be > 0 m, found {max_r:g}")
    if res_deg is None:
        notes.append(f"FLASER layout: no PARAM laser_front_laser_resolution, {n} readings taken as the default")
    return LaserLayout(n_beams=n, start_angle=start, angular_resolution=res,
                       max_range=max_r if max_r is not None else _FLASER_DEFAULT_MAX_M, fov=fov), notes


def _laser_offset(path, params):
    fwd = _param_float(path, params, "robot_frontlaser_offset")
    if fwd is None:
        fwd = _param_float(path, params, "robot_front_laser_offset")
    side = _param_float(path, params, "robot_frontlaser_side_offset") or 0.0
    ang = _param_float(path, params, "robot_frontlaser_angular_offset") or 0.0
    return (fwd or 0.0), side, ang


def _flipped(path, params):
    if "laser_front_laser_flipped" not in params:
        return False
    ln, v = params["laser_front_laser_flipped"]
    if v.lower() in ("1", "on", "true", "yes"):
        return True
    if v.lower() in ("0", "off", "false", "no"):
        return False
    raise LogError(f"{path}:{ln}: PARAM laser_front_laser_flipped must be 0/1 or on/off, found '{v}'")


# --------------------------------------------------------------------------- CARMEN


def _read_bytes(path):
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise LogError(f"{path}: cannot read the log ({e.strerror})") from None
    if raw[:2] == b"\x1f\x8b":
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError, zlib.error):
            raise LogError(f"{path}: not a valid gzip file (truncated or corrupt)") from None
    if b"\x00" in raw[:65536]:
        raise LogError(f"{path}: not a text log (binary data)")
    return raw


def is_carmen(path):
    """True when ``path`` looks like a CARMEN log (suffix, or a known message type near the top)."""
    path = Path(path)
    name = path.name.lower()
    if name.endswith(".gz"):
        name = name[:-3]
    if Path(name).suffix in (".clf", ".log", ".carmen"):
        return True
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    if head[:2] == b"\x1f\x8b":
        try:
            head = gzip.GzipFile(fileobj=io.BytesIO(head)).read(4096)
        except (OSError, EOFError, zlib.error):
            pass
    known = {b"FLASER", b"ROBOTLASER1", b"RAWLASER1", b"ODOM", b"PARAM"}
    return any(line.split()[:1] and line.split()[0] in known for line in head.splitlines())


# Message types whose numbers go through the kernel. Fields after the message name:
#   FLASER/RLASER   n r1..rn x y theta odom_x odom_y odom_theta ts
#   ROBOTLASER1     type start fov res max acc rem_mode n r1..rn m rem1..remm (11 pose/velocity) ts
#   RAWLASERk       type start fov res max acc rem_mode n r1..rn m rem1..remm ts
#   ODOM            x y theta tv rv accel ts;   TRUEPOS  x y theta odom_x odom_y odom_theta ts
_NUMERIC = (b"FLASER", b"RLASER", b"ROBOTLASER1", b"RAWLASER1", b"RAWLASER2", b"RAWLASER3",
            b"RAWLASER4", b"ODOM", b"TRUEPOS")


def _explain(path, line_no, kind, line):
    """The first thing wrong with a line the fast path rejected, as a LogError (slow, one line)."""
    tok = line.decode("utf-8", errors="replace").split()
    where = f"{path}:{line_no}"

    def token(i, what, convert, noun, sep=""):
        if i >= len(tok):
            raise LogError(f"{where}: {kind} line is too short ({len(tok)} fields), {what} missing")
        try:
            return convert(tok[i])
        except ValueError:
            raise LogError(f"{where}: {kind} {what}{sep} '{tok[i]}' is not {noun}") from None

    def num(i, what):
        return token(i, what, float, "a number", sep=":")

    def count(i, what, minimum):
        n = token(i, what, int, "an integer")
        if n < minimum:
            raise LogError(f"{where}: {kind} {what} must be >= {minimum}, found {n}")
        return n

    def need(n_fields, what):
        if len(tok) < n_fields:
            raise LogError(f"{where}: {kind} line {what} needs at least {n_fields} fields, found {len(tok)}")

    if kind in ("FLASER", "RLASER"):
        n = count(1, "num_readings", 1)
        need(2 + n + 7, f"with {n} readings")
        for i in range(2, 2 + n):
            num(i, "range")
        for i in range(2 + n, 2 + n + 7):
            num(i, "pose")
    elif kind.startswith("ROBOTLASER") or kind.startswith("RAWLASER"):
        for i in range(1, 8):
            num(i, "laser settings")
        n = count(8, "num_readings", 1)
        for i in range(9, 9 + n):
            num(i, "range")
        m = count(9 + n, "num_remissions", 0)
        for i in range(10 + n, 10 + n + m):
            num(i, "remission")
        tail = 12 if kind.startswith("ROBOTLASER") else 1
        need(10 + n + m + tail, f"with {n} readings and {m} remissions")
        for i in range(10 + n + m, 10 + n + m + tail):
            num(i, "pose" if tail == 12 and i < 10 + n + m + 11 else "timestamp")
    else:  # ODOM, TRUEPOS
        need(8, "")
        for i in range(1, 8):
            num(i, "pose")
    raise LogError(f"{where}: {kind} line is malformed")  # pragma: no cover - kernel stricter than float()


def _numbers(buf, starts, ends):
    """Numbers of each line (after its name, up to the first non-number): flat values, offsets."""
    starts = np.ascontiguousarray(starts, dtype=np.int64)
    ends = np.ascontiguousarray(ends, dtype=np.int64)
    counts, slow = _count_numbers(buf, starts, ends)
    offsets = np.zeros(len(starts) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    slow_offsets = np.zeros(len(starts) + 1, dtype=np.int64)
    np.cumsum(slow, out=slow_offsets[1:])
    vals = np.empty(int(offsets[-1]), dtype=np.float64)
    n_slow = int(slow_offsets[-1])
    idx, t0, t1 = (np.empty(n_slow, dtype=np.int64) for _ in range(3))
    _fill_numbers(buf, starts, ends, offsets, slow_offsets, vals, idx, t0, t1)
    raw = buf.tobytes() if n_slow else b""
    for p, a, b in zip(idx, t0, t1):  # long mantissas, big exponents: rare in logs
        vals[p] = float(raw[a:b])
    return vals, offsets, counts


def _gather(vals, first, width):
    """(L, width) block: ``vals[first[l] + j]``."""
    return vals[np.asarray(first)[:, None] + np.arange(width)[None, :]]


class _Kind:
    """The lines of one numeric message type: positions, line numbers, and their numbers."""

    def __init__(self, name):
        self.name = name
        self.rows = []  # indices into the line list

    def parse(self, path, buf, starts, ends, lines):
        rows = np.array(self.rows, dtype=np.int64)
        self.line_nos = rows + 1
        self.vals, self.off, self.counts = _numbers(buf, starts[rows], ends[rows])
        self._lines = lines
        self._path = path
        self.n = 0

    def fail(self, mask):
        """Raise the error of the first line in ``mask``."""
        i = int(np.argmax(mask))
        row = self.rows[i]
        _explain(self._path, row + 1, self.name, self._lines[row])

    def integer_at(self, pos, minimum):
        """Field ``pos`` (per line) as an int array, checked integral and >= minimum."""
        if len(self.vals) == 0:
            self.fail(np.ones(len(self.rows), bool))
        v = self.vals[np.minimum(self.off[:-1] + pos, len(self.vals) - 1)]
        ok = (pos < self.counts) & np.isfinite(v) & (v == np.floor(v)) & (v >= minimum) & (v < 1e7)
        if not ok.all():
            self.fail(~ok)
        return v.astype(np.int64)


def _scan_kind(k):
    """Ranges and tail fields of a laser message type (FLASER-like or RAWLASER-like)."""
    if k.name in ("FLASER", "RLASER"):
        n = k.integer_at(np.zeros(len(k.rows), np.int64), 1)
        need = 1 + n + 7
        if not (k.counts >= need).all():
            k.fail(k.counts < need)
        _one_count(k, n)
        n0 = int(n[0])
        block = _gather(k.vals, k.off[:-1] + 1, n0 + 7)
        return None, block[:, :n0], block[:, n0:]
    n = k.integer_at(np.full(len(k.rows), 7), 1)
    m = k.integer_at(8 + n, 0)
    tail = 12 if k.name.startswith("ROBOTLASER") else 1
    need = 9 + n + m + tail
    if not (k.counts >= need).all():
        k.fail(k.counts < need)
    _one_count(k, n)
    n0 = int(n[0])
    head = _gather(k.vals, k.off[:-1], 7)
    ranges = _gather(k.vals, k.off[:-1] + 8, n0)
    tails = _gather(k.vals, k.off[:-1] + 9 + n0 + m, tail)
    return head, ranges, tails


def _one_count(k, n):
    differs = n != n[0]
    if differs.any():
        i = int(np.argmax(differs))
        raise LogError(f"{k._path}:{k.line_nos[i]}: {k.name} has {n[i]} readings, line {k.line_nos[0]} "
                       f"has {n[0]} (one laser layout per log)")


def read_carmen(path, *, laser=None, max_pose_gap_s=1.0):
    """Read the laser scans of a CARMEN log (``.clf``/``.log``, optionally gzipped) as a :class:`ScanLog`.

    Numbers are parsed by a numba kernel over the file's bytes (the 4791-scan Freiburg log in
    well under a second); a line it rejects is re-read slowly to say what is wrong with it.

    Parameters
    ----------
    path : str or Path
    laser : {None, "ROBOTLASER1", "FLASER", "RAWLASER1"}, keyword-only
        Which laser lines make the stream; None: the first of those present, in that order.
    max_pose_gap_s : float, keyword-only
        RAWLASER1 only: the largest time between a scan and the ODOM pose(s) it is paired with.

    Returns
    -------
    ScanLog
        Scans in file order, ``id_name == "line"``.

    Raises
    ------
    LogError
        ``path:line: …`` for a malformed line of any type read, a beam count or laser setting
        that changes within the stream, a RAWLASER1 scan without an ODOM pose near it;
        ``path: …`` when the file cannot be read or holds no laser scan.
    """
    if laser is not None and laser not in CARMEN_LASERS:
        raise ValueError(f"laser must be one of {CARMEN_LASERS} or None, got {laser!r}")
    path = Path(path)
    raw = _read_bytes(path)
    buf = np.frombuffer(raw, dtype=np.uint8)
    nl = np.flatnonzero(buf == 10)
    starts = np.concatenate([[0], nl + 1]).astype(np.int64)
    ends = np.concatenate([nl, [len(buf)]]).astype(np.int64)
    lines = raw.split(b"\n")
    kinds = {name: _Kind(name.decode()) for name in _NUMERIC}
    params = {}
    for row, line in enumerate(lines):
        head = line[:20].split(None, 1)
        if not head or head[0][:1] == b"#":
            continue
        k = kinds.get(head[0])
        if k is not None:
            k.rows.append(row)
            continue
        name = head[0]
        if name in (b"PARAM", b"NEFF", b"SYNC"):
            tok = line.decode("utf-8", errors="replace").split()
            if name == b"PARAM":
                if len(tok) < 3:
                    raise LogError(f"{path}:{row + 1}: PARAM line needs a name and a value, found {len(tok)} fields")
                params[tok[1]] = (row + 1, tok[2])
            elif name == b"NEFF":
                if len(tok) < 2 or not _is_number(tok[1]):
                    got = f"'{tok[1]}'" if len(tok) > 1 else "nothing"
                    raise LogError(f"{path}:{row + 1}: NEFF needs a number, found {got}")
            elif len(tok) < 2:
                raise LogError(f"{path}:{row + 1}: SYNC line needs a tag")
        # other message types (GPS, SONAR, ...) are not ours to read
    for k in kinds.values():
        k.parse(path, buf, starts, ends, lines)
    blocks = {}
    for k in kinds.values():
        if not k.rows:
            continue
        if k.name in ("ODOM", "TRUEPOS"):
            if not (k.counts >= 7).all():
                k.fail(k.counts < 7)
            blocks[k.name] = (None, None, _gather(k.vals, k.off[:-1], 7))
        else:
            blocks[k.name] = _scan_kind(k)
    present = [name for name in CARMEN_LASERS if name in blocks]
    if laser is None:
        if not present:
            raise LogError(f"{path}: no laser scan in the log (no FLASER, ROBOTLASER1 or RAWLASER1 line)")
        laser = present[0]
    elif laser not in present:
        raise LogError(f"{path}: no {laser} line in the log (it has: {', '.join(present) or 'no laser lines'})")
    k = kinds[laser.encode()]
    head, ranges, tail = blocks[laser]
    line_nos = k.line_nos
    n = ranges.shape[1]
    if not np.isfinite(tail).all():
        bad = ~np.isfinite(tail).all(axis=1)
        i = int(np.argmax(bad))
        raise LogError(f"{path}:{line_nos[i]}: {laser} pose or timestamp is not a finite number")
    fwd, side, ang = _laser_offset(path, params)
    if laser == "FLASER":
        layout, notes = _flaser_layout(path, n, params)
        pose, odom, ts = tail[:, 0:3], tail[:, 3:6], tail[:, 6]
        robot_pose = odom.copy()
        pose = pose.copy()
        if fwd or side or ang:
            # x y theta is the laser pose as CARMEN documents it; where it equals the odometry
            # pose, the log stored the robot pose there, and the laser sits at the offset.
            same = np.all(np.abs(pose - odom) < 1e-9, axis=1)
            if same.any():
                pose[same] = _offset_pose(pose[same], fwd, side, ang)
        if _flipped(path, params):
            ranges = ranges[:, ::-1]
        ranges = _no_return(ranges, max_range=layout.max_range, margin=_NO_RETURN_MARGIN_M)
        return ScanLog(source=str(path), kind=laser, layout=layout, ranges=ranges, poses=pose,
                       robot_poses=robot_pose, timestamps=ts.copy(), ids=line_nos,
                       pose_source="FLASER line", notes=tuple(notes))
    # ROBOTLASER1 / RAWLASER1: the layout is on every line
    if not np.isfinite(head[:, 1:5]).all():
        i = int(np.argmax(~np.isfinite(head[:, 1:5]).all(axis=1)))
        raise LogError(f"{path}:{line_nos[i]}: {laser} laser settings are not finite numbers")
    start, fov, res, max_r = (float(v) for v in head[0, 1:5])
    if not (fov > 0 and res > 0 and max_r > 0):
        raise LogError(f"{path}:{line_nos[0]}: {laser} needs positive field_of_view, angular_resolution "
                       f"and maximum_range, found {fov:g}, {res:g}, {max_r:g}")
    if (n - 1) * res > 2 * math.pi + 1e-6:
        raise LogError(f"{path}:{line_nos[0]}: {laser} {n} readings at {math.degrees(res):g}° span more than 360°")
    differs = ~np.all(np.abs(head[:, 1:5] - head[0, 1:5]) <= 1e-9, axis=1)
    if differs.any():
        i = int(np.argmax(differs))
        raise LogError(f"{path}:{line_nos[i]}: {laser} laser settings differ from line {line_nos[0]} "
                       "(one laser layout per log)")
    layout = LaserLayout(n_beams=n, start_angle=start, angular_resolution=res, max_range=max_r, fov=fov)
    ranges = _no_return(ranges, max_range=max_r, margin=_NO_RETURN_MARGIN_M)
    if laser == "ROBOTLASER1":
        return ScanLog(source=str(path), kind=laser, layout=layout, ranges=ranges,
                       poses=np.ascontiguousarray(tail[:, 0:3]), robot_poses=np.ascontiguousarray(tail[:, 3:6]),
                       timestamps=tail[:, 11].copy(), ids=line_nos, pose_source="ROBOTLASER1 line")
    # RAWLASER1: no pose on the line; pair with ODOM by timestamp
    ts = tail[:, 0].copy()
    if "ODOM" not in blocks:
        raise LogError(f"{path}: RAWLASER1 lines carry no pose and the log has no ODOM line to pair them with")
    odom = blocks["ODOM"][2]
    if not np.isfinite(odom).all():
        i = int(np.argmax(~np.isfinite(odom).all(axis=1)))
        raise LogError(f"{path}:{kinds[b'ODOM'].line_nos[i]}: ODOM pose or timestamp is not a finite number")
    robot_pose, gap = poses_at(ts, odom[:, 6], odom[:, 0:3], max_gap_s=max_pose_gap_s)
    bad = ~np.isfinite(robot_pose[:, 0])
    if bad.any():
        i = int(np.argmax(bad))
        raise LogError(f"{path}:{line_nos[i]}: RAWLASER1 at t = {ts[i]:.3f} s is {gap[i]:.3g} s from the nearest "
                       f"ODOM pose (more than track.max_pose_gap_s = {max_pose_gap_s:g} s)")
    pose = _offset_pose(robot_pose, fwd, side, ang)
    return ScanLog(source=str(path), kind=laser, layout=layout, ranges=ranges, poses=pose,
                   robot_poses=robot_pose, timestamps=ts, ids=line_nos, pose_source="ODOM (interpolated)",
                   notes=("RAWLASER1 poses are odometry (they drift); ROBOTLASER1 or FLASER lines carry "
                          "corrected poses",))


def _is_number(t):
    try:
        float(t)
        return True
    except ValueError:
        return False


def parse_carmen(path, *, laser=None):
    """The scans of a CARMEN log as a list of :class:`LaserReading` (:func:`read_carmen`, per scan)."""
    return read_carmen(path, laser=laser).readings()


# --------------------------------------------------------------------------- resampling


def resample_scans(log, n_beams):
    """Resample every scan of a :class:`ScanLog` onto the simulated 360° beam layout.

    Target beam k points at 2πk/n_beams counter-clockwise from the laser's heading. It takes
    the recorded beam nearest in angle when that is within half a recorded step; target beams
    outside the field of view and no-return readings are ``inf`` (the caller decides what
    fills them: the model's maximum range today, ray casting in the map with
    ``--complete-from-map``).

    Returns
    -------
    ranges : (N, n_beams) ndarray of float64
        Metres, inf where nothing was measured.
    covered : (n_beams,) ndarray of bool
        Target beams inside the recorded field of view (the same for every scan).
    """
    n_beams = int(n_beams)
    if n_beams < 1:
        raise ValueError(f"n_beams must be >= 1, got {n_beams}")
    lay = log.layout
    idx, covered = _beam_map(n_beams, lay.n_beams, lay.start_angle, lay.angular_resolution)
    out = np.full((len(log), n_beams), np.inf)
    out[:, covered] = log.ranges[:, idx[covered]]
    return out, covered


def _beam_map(n_beams, n, start, res):
    span = (n - 1) * res
    angles = 2 * math.pi * np.arange(n_beams) / n_beams
    rel = np.mod(angles - start, 2 * math.pi)
    half = 0.5 * res
    idx = np.rint(rel / res).astype(np.int64)
    near_start = (2 * math.pi - rel) <= half + 1e-12  # just below 2π: half a step before beam 0
    idx = np.where(near_start, 0, idx)
    covered = (rel <= span + half + 1e-12) | near_start
    return np.clip(idx, 0, n - 1), covered


def resample_scan(reading, n_beams, *, fill="max_range"):
    """Resample one recorded scan onto the simulated beam layout.

    Target beam k points at 2πk/n_beams counter-clockwise from the laser's heading. Each
    target beam within half an angular step of a recorded beam takes the nearest recorded one
    (``fov`` is not consulted). Readings that are not finite, ≤ 0 or above the maximum range
    become the maximum range.

    Parameters
    ----------
    reading : LaserReading
    n_beams : int
    fill : {"max_range", "nearest"}, keyword-only
        Beams outside the field of view: the maximum range or the range of the nearest edge
        beam of the scan.

    Returns
    -------
    ranges : (n_beams,) ndarray of float64
        Metres.
    covered : float
        Fraction of the target beams inside the recorded field of view (1.0 for 360°).
    """
    n_beams = int(n_beams)
    if n_beams < 1:
        raise ValueError(f"n_beams must be >= 1, got {n_beams}")
    if fill not in ("max_range", "nearest"):
        raise ValueError(f"fill must be 'max_range' or 'nearest', got {fill!r}")
    r = np.asarray(reading.ranges, dtype=np.float64)
    n = r.size
    mr = float(reading.max_range)
    r = np.where(np.isfinite(r) & (r > 0) & (r <= mr), r, mr)
    res = float(reading.angular_resolution)
    idx, covered_mask = _beam_map(n_beams, n, float(reading.start_angle), res)
    out = np.full(n_beams, mr)
    out[covered_mask] = r[idx[covered_mask]]
    if fill == "nearest" and not covered_mask.all():
        span = (n - 1) * res
        angles = 2 * math.pi * np.arange(n_beams) / n_beams
        rel = np.mod(angles - reading.start_angle, 2 * math.pi)
        gap = ~covered_mask
        past_end = rel[gap] - span
        before_start = 2 * math.pi - rel[gap]
        out[gap] = np.where(past_end <= before_start, r[n - 1], r[0])
    return out, float(covered_mask.mean())


# --------------------------------------------------------------------------- any recording


def recording_kind(path):
    """``"bag"`` (ROS 1 ``.bag``, ROS 2 ``.db3``/``.mcap`` or bag folder), ``"carmen"`` or ``"csv"``."""
    from topomap.bags import is_bag

    if is_bag(path):
        return "bag"
    return "carmen" if is_carmen(path) else "csv"


def read_recording(path, *, scan_topic=None, pose_topic=None, max_pose_gap_s=0.5, map_frame="map"):
    """Scans with poses from a CARMEN log or a ROS bag, whichever ``path`` is.

    Parameters
    ----------
    path : str or Path
    scan_topic, pose_topic : str or None, keyword-only
        Bags only (see :func:`topomap.bags.read_bag`); a LogError for a CARMEN log.
    max_pose_gap_s : float, keyword-only
        Largest time between a scan and the pose(s) it takes (setting ``track.max_pose_gap_s``).
    map_frame : str, keyword-only
        Bags only: the frame poses are wanted in (setting ``track.map_frame``).

    Returns
    -------
    ScanLog
    """
    path = Path(path)
    if recording_kind(path) == "bag":
        from topomap.bags import read_bag

        return read_bag(path, scan_topic=scan_topic, pose_topic=pose_topic,
                        max_pose_gap_s=max_pose_gap_s, map_frame=map_frame)
    if scan_topic is not None or pose_topic is not None:
        raise LogError(f"{path}: --scan-topic and --pose-topic are for ROS bags; this is a CARMEN log")
    return read_carmen(path, max_pose_gap_s=max_pose_gap_s)
