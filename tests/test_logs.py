"""Tests of topomap.logs: CARMEN logs read right (layouts, poses, every line type), the number
kernel against float(), pose pairing against a loop, resampling, and malformed lines."""

import gzip
import math
import os
from pathlib import Path

import numpy as np
import pytest

from tests.naive_logs import naive_carmen_scans, naive_pose_at
from topomap.errors import LogError, TrajectoryError
from topomap.logs import (
    LaserReading,
    _numbers,
    parse_carmen,
    poses_at,
    read_carmen,
    resample_scan,
    resample_scans,
)

LOGS = Path(__file__).resolve().parents[2] / "shared" / "data" / "logs"
DEG = math.pi / 180
needs_logs = pytest.mark.skipif(not LOGS.is_dir(), reason="../shared/data/logs not present")
# With numba off (make test-nojit) the number kernel runs as Python: minutes for the big logs.
NOJIT = os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0")
big_log = pytest.mark.skipif(NOJIT, reason="a 9 MB log through the kernel as Python takes minutes")


def _flaser(n=181, x=1.0, y=2.0, th=0.5, ox=1.1, oy=2.1, oth=0.49, ts=1234.5, r=None):
    ranges = " ".join(f"{1 + 0.01 * i:.2f}" for i in range(n)) if r is None else " ".join(r)
    return f"FLASER {n} {ranges} {x} {y} {th} {ox} {oy} {oth} {ts} nohost 0.1"


def _robotlaser(n=361, start=-3.14159265, fov=6.28318531, ts=99.25, ranges="2.5"):
    rs = " ".join(ranges for _ in range(n))
    return (
        f"ROBOTLASER1 0 {start} {fov} {2 * math.pi / n} 30.0 0.01 0 {n} {rs} "
        f"2 0.5 0.6 3.0 4.0 1.57 2.9 4.1 1.5 0.3 0.1 0.5 0.4 0.0 {ts} host 0.2"
    )


def _rawlaser(ts, n=5, res=0.5 * DEG):
    rs = " ".join("1.5" for _ in range(n))
    return f"RAWLASER1 0 {-(n - 1) * res / 2} {(n - 1) * res} {res} 81.92 0.05 0 {n} {rs} 0 {ts} host 0.0"


def _write(tmp_path, text, name="run.clf"):
    p = tmp_path / name
    p.write_text(text)
    return p


# --------------------------------------------------------------------------- number kernel


def _kernel_parse(text):
    raw = text.encode()
    buf = np.frombuffer(raw, np.uint8)
    vals, off, counts = _numbers(buf, np.array([0]), np.array([len(raw)]))
    return vals, int(counts[0])


def test_number_kernel_equals_float_on_random_tokens():
    rng = np.random.default_rng(0)
    toks = []
    for _ in range(3000):
        kind = rng.integers(6)
        v = rng.normal() * 10.0 ** rng.integers(-8, 12)
        if kind == 0:
            toks.append(f"{v:.{rng.integers(0, 10)}f}")
        elif kind == 1:
            toks.append(f"{v:.{rng.integers(0, 12)}e}")
        elif kind == 2:
            toks.append(repr(float(np.float32(v))))
        elif kind == 3:
            toks.append(str(int(v)))
        elif kind == 4:
            toks.append(f"{v:.6g}".upper())
        else:
            toks.append(rng.choice(["0", "-0", "+1.5", ".5", "5.", "1e5", "-2E-3", "00012.50", "1134864630.032484"]))
    vals, n = _kernel_parse("MSG " + " ".join(toks) + " host 1.0")
    assert n == len(toks)
    np.testing.assert_array_equal(vals, [float(t) for t in toks])


def test_number_kernel_specials_and_stop():
    vals, n = _kernel_parse("X nan -inf Infinity +INF 1.0 1.2.3 4")
    assert n == 5
    assert math.isnan(vals[0]) and vals[1] == -math.inf and vals[2] == math.inf and vals[3] == math.inf
    for bad in ("1.2.3", "e5", "-", ".", "1e", "1e+", "0x10", "nanx", "1_0", "inff"):
        assert _kernel_parse(f"X {bad} 2")[1] == 0, bad


# --------------------------------------------------------------------------- CARMEN layouts


def test_flaser_default_layouts(tmp_path):
    for n, res, start in ((180, DEG, -90 * DEG), (181, DEG, -90 * DEG), (360, 0.5 * DEG, -90 * DEG),
                          (361, 0.5 * DEG, -90 * DEG), (401, 0.25 * DEG, -50 * DEG), (91, 2 * DEG, -90 * DEG)):
        log = read_carmen(_write(tmp_path, _flaser(n) + "\n"))
        assert log.layout.n_beams == n
        assert log.layout.angular_resolution == pytest.approx(res), n
        assert log.layout.start_angle == pytest.approx(start), n
        assert log.layout.max_range == 50.0  # FLASER without PARAM: no return at 50 m
        assert log.ranges.dtype == np.float32 and log.ranges.shape == (1, n)


def test_flaser_layout_from_param_lines(tmp_path):
    text = ("PARAM laser_front_laser_resolution 0.5 h 0\nPARAM laser_front_laser_fov 180 h 0\n"
            "PARAM robot_front_laser_max 80.99 h 0\n" + _flaser(361) + "\n")
    lay = read_carmen(_write(tmp_path, text)).layout
    assert lay.angular_resolution == pytest.approx(0.5 * DEG)
    assert lay.start_angle == pytest.approx(-90 * DEG) and lay.fov == pytest.approx(math.pi)
    assert lay.max_range == 80.99
    # fov in radians (as in the CSAIL log) and a 1° resolution: start at -fov/2
    text = "PARAM laser_front_laser_resolution 1.0\nPARAM laser_front_laser_fov 3.14159\n" + _flaser(181) + "\n"
    lay = read_carmen(_write(tmp_path, text)).layout
    assert lay.angular_resolution == pytest.approx(DEG) and lay.start_angle == pytest.approx(-math.pi / 2, abs=1e-5)


def test_flaser_flipped_laser_is_reversed(tmp_path):
    r = [f"{1 + i}" for i in range(5)]
    log = read_carmen(_write(tmp_path, "PARAM laser_front_laser_flipped 1\n" + _flaser(5, r=r) + "\n"))
    np.testing.assert_array_equal(log.ranges[0], [5, 4, 3, 2, 1])


def test_flaser_no_return_and_offset(tmp_path):
    r = ["1.5", "81.91", "0", "49.96", "49.9", "nan"]
    text = ("PARAM robot_frontlaser_offset 0.25\n"
            + _flaser(6, r=r, x=1.0, y=2.0, th=math.pi / 2, ox=1.0, oy=2.0, oth=math.pi / 2) + "\n"
            + _flaser(6, r=r, x=5.0, y=6.0, th=0.0, ox=4.0, oy=6.0, oth=0.0, ts=1235.0) + "\n")
    log = read_carmen(_write(tmp_path, text))
    inf = np.inf
    np.testing.assert_array_equal(log.ranges[0], np.float32([1.5, inf, inf, inf, 49.9, inf]))
    # line 2: x y theta equal the odometry, so they are the robot pose and the laser sits 0.25 m ahead
    np.testing.assert_allclose(log.poses[0], [1.0, 2.25, math.pi / 2], atol=1e-12)
    np.testing.assert_allclose(log.robot_poses[0], [1.0, 2.0, math.pi / 2])
    # line 3: x y theta differ from the odometry: the laser pose as CARMEN writes it
    np.testing.assert_array_equal(log.poses[1], [5.0, 6.0, 0.0])
    assert log.ids.tolist() == [2, 3] and log.timestamps.tolist() == [1234.5, 1235.0]
    assert log.where(1).endswith("run.clf:3")


def test_robotlaser_is_preferred_and_carries_its_layout(tmp_path):
    p = _write(tmp_path, "# a CARMEN log\nPARAM robot_frontlaser_offset 0.0 nohost 0\n"
               "ODOM 1.0 2.0 0.5 0.0 0.0 0.0 12.0 nohost 0.0\n" + _flaser() + "\n\n" + _robotlaser() + "\n")
    log = read_carmen(p)
    assert log.kind == "ROBOTLASER1" and len(log) == 1 and log.ids.tolist() == [6]
    lay = log.layout
    assert lay.n_beams == 361 and lay.max_range == 30.0 and lay.fov == pytest.approx(2 * math.pi)
    assert lay.start_angle == pytest.approx(-math.pi)
    assert log.poses[0].tolist() == [3.0, 4.0, 1.57] and log.robot_poses[0].tolist() == [2.9, 4.1, 1.5]
    assert log.timestamps[0] == 99.25
    f = read_carmen(p, laser="FLASER")
    assert f.kind == "FLASER" and f.ids.tolist() == [4] and f.poses[0].tolist() == [1.0, 2.0, 0.5]
    # the per-scan view keeps the old record's fields
    (r,) = parse_carmen(p)
    assert isinstance(r, LaserReading) and r.kind == "ROBOTLASER1" and r.line_no == 6
    assert r.pose == (3.0, 4.0, 1.57) and r.ranges.shape == (361,) and r.timestamp == 99.25
    # a ScanLog is a sequence of LaserReading
    both = read_carmen(p, laser="FLASER")
    assert [r.kind for r in both] == ["FLASER"] and both[0].line_no == 4 and both[-1].line_no == 4
    assert len(both[:0]) == 0 and both[0:1].ids.tolist() == [4]
    with pytest.raises(IndexError):
        both[1]
    with pytest.raises(LogError, match=r"run\.clf: no RAWLASER1 line in the log \(it has: ROBOTLASER1, FLASER\)"):
        read_carmen(p, laser="RAWLASER1")


def test_rawlaser_paired_with_odom_by_time(tmp_path):
    text = ("PARAM robot_frontlaser_offset 0.1\n"
            "ODOM 0.0 0.0 0.0 0 0 0 10.0 h 0\n"
            "ODOM 1.0 0.0 1.0 0 0 0 11.0 h 0\n"
            + _rawlaser(10.25) + "\n" + _rawlaser(11.0) + "\n")
    log = read_carmen(_write(tmp_path, text), max_pose_gap_s=1.0)
    assert log.kind == "RAWLASER1" and log.layout.n_beams == 5
    np.testing.assert_allclose(log.robot_poses, [[0.25, 0, 0.25], [1.0, 0, 1.0]])
    np.testing.assert_allclose(log.poses[1], [1.0 + 0.1 * math.cos(1.0), 0.1 * math.sin(1.0), 1.0])
    with pytest.raises(LogError, match=r"run\.clf:5: RAWLASER1 at t = 11\.000 s is 1 s from the nearest ODOM "
                                       r"pose \(more than track\.max_pose_gap_s = 0\.5 s\)"):
        read_carmen(_write(tmp_path, text.replace("11.0 h 0\n", "12.0 h 0\n", 1)), max_pose_gap_s=0.5)
    with pytest.raises(LogError, match=r"RAWLASER1 lines carry no pose and the log has no ODOM"):
        read_carmen(_write(tmp_path, _rawlaser(1.0) + "\n"))


def test_gzip_is_read_transparently(tmp_path):
    text = _flaser() + "\n" + _flaser(ts=1300.0) + "\n"
    plain = read_carmen(_write(tmp_path, text))
    gz = tmp_path / "run.clf.gz"
    gz.write_bytes(gzip.compress(text.encode()))
    packed = read_carmen(gz)
    np.testing.assert_array_equal(plain.ranges, packed.ranges)
    np.testing.assert_array_equal(plain.poses, packed.poses)
    cut = tmp_path / "cut.clf.gz"
    cut.write_bytes(gzip.compress(text.encode())[:40])
    with pytest.raises(LogError, match=r"cut\.clf\.gz: not a valid gzip file"):
        read_carmen(cut)


@pytest.mark.parametrize(
    "line, match",
    [
        ("FLASER 3 1.0 2.0 1 2 3 4 5 6 7", r"run\.clf:2: FLASER line with 3 readings needs at least 12 fields, found 11"),
        ("FLASER 3 1.0 x 3.0 1 2 3 4 5 6 7 h 0", r"run\.clf:2: FLASER range: 'x' is not a number"),
        ("FLASER 3 1.0 2 3.0 1 2 y 4 5 6 7 h 0", r"run\.clf:2: FLASER pose: 'y' is not a number"),
        (_flaser(oy="nan"), r"run\.clf:2: FLASER pose or timestamp is not a finite number"),
        ("FLASER abc", r"run\.clf:2: FLASER num_readings 'abc' is not an integer"),
        ("FLASER 0 1 2 3 4 5 6 7", r"run\.clf:2: FLASER num_readings must be >= 1, found 0"),
        ("FLASER 5 " + " ".join(["1"] * 12), r"run\.clf:2: FLASER has 5 readings, line 1 has 181"),
        ("ROBOTLASER1 0 -1.5 3.1 0.1 30 0.01 0 2 1.0 1.0 0 1 2 3 4 5",
         r"run\.clf:2: ROBOTLASER1 line with 2 readings and 0 remissions needs at least 24 fields, found 17"),
        ("ROBOTLASER1 0 -1.5", r"run\.clf:2: ROBOTLASER1 line is too short"),
        ("ROBOTLASER1 0 -1.5 3.1 0.1 30 0.01 0 2 1.0 1.0 -1", r"ROBOTLASER1 num_remissions must be >= 0, found -1"),
        ("RAWLASER1 0 -1.5 3.1 0.1 30 0.01 0 2 1.0 1.0 0", r"run\.clf:2: RAWLASER1 line with 2 readings and 0 remissions"),
        ("ODOM 1 2 3 0 0", r"run\.clf:2: ODOM line needs at least 8 fields, found 6"),
        ("ODOM 1 2 q 0 0 0 1 h 0", r"run\.clf:2: ODOM pose: 'q' is not a number"),
        ("TRUEPOS 1 2", r"run\.clf:2: TRUEPOS line needs at least 8 fields"),
        ("NEFF", r"run\.clf:2: NEFF needs a number, found nothing"),
        ("NEFF ten", r"run\.clf:2: NEFF needs a number, found 'ten'"),
        ("PARAM lonely", r"run\.clf:2: PARAM line needs a name and a value"),
        ("SYNC", r"run\.clf:2: SYNC line needs a tag"),
        ("PARAM robot_front_laser_max -3", r"run\.clf:2: PARAM robot_front_laser_max must be > 0 m"),
        ("PARAM laser_front_laser_resolution fine", r"run\.clf:2: PARAM laser_front_laser_resolution 'fine' is not a number"),
        ("PARAM laser_front_laser_resolution 5", r"run\.clf:2: PARAM laser_front_laser_resolution 5° does not fit FLASER"),
        ("PARAM laser_front_laser_flipped maybe", r"run\.clf:2: PARAM laser_front_laser_flipped must be 0/1"),
    ],
)
def test_malformed_lines_name_file_and_line(tmp_path, line, match):
    p = _write(tmp_path, f"{_flaser()}\n{line}\n")
    with pytest.raises(LogError, match=match):
        read_carmen(p)


def test_robotlaser_layout_must_not_change(tmp_path):
    p = _write(tmp_path, _robotlaser() + "\n" + _robotlaser(start=-3.0) + "\n")
    with pytest.raises(LogError, match=r"run\.clf:2: ROBOTLASER1 laser settings differ from line 1"):
        read_carmen(p)


def test_empty_missing_and_binary_logs(tmp_path):
    with pytest.raises(LogError, match="empty.clf: no laser scan in the log"):
        read_carmen(_write(tmp_path, "# nothing\nODOM 1 2 3 0 0 0 1 h 0\n", "empty.clf"))
    with pytest.raises(TrajectoryError, match="missing.clf: cannot read"):
        read_carmen(tmp_path / "missing.clf")
    b = tmp_path / "bin.clf"
    b.write_bytes(b"FLASER\x00\x01\x02")
    with pytest.raises(LogError, match=r"bin\.clf: not a text log"):
        read_carmen(b)


# --------------------------------------------------------------------------- the shared real logs


@needs_logs
@pytest.mark.parametrize("name, kind, n, res_deg, count", [
    pytest.param("freiburg-079-in-map.clf.gz", "FLASER", 360, 0.5, 4791, marks=big_log),
    ("aces-corrected.log.gz", "FLASER", 180, 1.0, 440),
    pytest.param("csail-newcarmen.log.gz", "ROBOTLASER1", 361, 0.5, 1988, marks=big_log),
])
def test_shared_logs_equal_the_plain_python_reading(name, kind, n, res_deg, count):
    log = read_carmen(LOGS / name)
    assert log.kind == kind and len(log) == count
    assert log.layout.n_beams == n and math.degrees(log.layout.angular_resolution) == pytest.approx(res_deg, rel=1e-4)
    assert log.layout.start_angle == pytest.approx(-math.pi / 2, abs=1e-6)
    ranges, tail, nos = naive_carmen_scans(LOGS / name, kind)
    np.testing.assert_array_equal(log.ids, nos)
    no_return = ranges >= log.layout.max_range - 0.05
    assert no_return.any()  # each of these logs has no-return readings (81.91 m or 50 m)
    np.testing.assert_array_equal(log.ranges, np.where(no_return, np.inf, ranges).astype(np.float32))
    if kind == "FLASER":
        np.testing.assert_array_equal(log.robot_poses, tail[:, 3:6])
        np.testing.assert_array_equal(log.timestamps, tail[:, 6])
    else:
        np.testing.assert_array_equal(log.poses, tail[:, 0:3])
        np.testing.assert_array_equal(log.timestamps, tail[:, 11])


@needs_logs
@big_log
def test_shared_logs_every_line_type():
    # Freiburg 079 in the map frame: PARAM gives 0.5° and 80.99 m, and the laser 4 cm behind the robot
    log = read_carmen(LOGS / "freiburg-079-in-map.clf.gz")
    assert log.layout.max_range == 80.99
    d = log.poses[:, :2] - log.robot_poses[:, :2]
    np.testing.assert_allclose(np.hypot(d[:, 0], d[:, 1]), 0.04, atol=1e-9)
    # NEFF and ODOM lines (the published Freiburg log) are parsed and checked too
    assert len(read_carmen(LOGS / "freiburg-079-corrected.log.gz")) == 4791
    # the CSAIL log's RAWLASER1 twin of each ROBOTLASER1 line, with poses from ODOM
    raw = read_carmen(LOGS / "csail-newcarmen.log.gz", laser="RAWLASER1")
    assert len(raw) == 1988 and raw.layout.n_beams == 361 and np.isfinite(raw.poses).all()


# --------------------------------------------------------------------------- pose pairing


def test_poses_at_equals_the_loop():
    rng = np.random.default_rng(4)
    pt = np.sort(rng.uniform(0, 20, 40))
    pp = np.column_stack([rng.normal(size=40), rng.normal(size=40), rng.uniform(-math.pi, math.pi, 40)])
    t = np.concatenate([rng.uniform(-1, 21, 300), pt[:5]])
    got, gap = poses_at(t, pt, pp, max_gap_s=0.4)
    for i, ti in enumerate(t):
        want = naive_pose_at(ti, pt, pp, 0.4)
        if want is None:
            assert np.isnan(got[i]).all() and gap[i] > 0.4
        else:
            np.testing.assert_allclose(got[i], want, atol=1e-12)


def test_poses_at_yaw_takes_the_short_way():
    got, _ = poses_at([0.5], [0.0, 1.0], [[0, 0, math.pi - 0.1], [0, 0, -math.pi + 0.1]], max_gap_s=1.0)
    assert abs(abs(got[0, 2]) - math.pi) < 1e-12


# --------------------------------------------------------------------------- resampling


def _reading(ranges, start, res, max_range=10.0):
    n = len(ranges)
    return LaserReading(
        ranges=np.asarray(ranges, float), start_angle=start, fov=(n - 1) * res,
        angular_resolution=res, max_range=max_range, pose=(0, 0, 0), robot_pose=(0, 0, 0),
        line_no=1, kind="FLASER", timestamp=0.0,
    )


def test_resample_front_laser_half_coverage():
    ranges = np.arange(181) * 0.01 + 1.0           # beam i at -90 + i degrees
    ranges[5] = 0.0                                # invalid -> max range
    reading = _reading(ranges, -90 * DEG, DEG)
    out, cov = resample_scan(reading, 360)
    assert cov == pytest.approx(181 / 360)
    assert out[0] == pytest.approx(ranges[90])     # straight ahead
    assert out[45] == pytest.approx(ranges[135])   # 45 deg left
    assert out[270] == pytest.approx(ranges[0])    # -90 deg
    assert out[275] == 10.0                        # the invalid reading
    assert out[180] == 10.0                        # behind: max range fill
    near, _ = resample_scan(reading, 360, fill="nearest")
    assert near[91] == pytest.approx(ranges[180]) and near[269] == pytest.approx(ranges[0])
    np.testing.assert_array_equal(near[:91], out[:91])


def test_resample_full_circle_scanner():
    n = 720
    res = 2 * math.pi / n
    ranges = np.linspace(1, 5, n)
    out, cov = resample_scan(_reading(ranges, -math.pi, res), 360)
    assert cov == 1.0
    idx = (np.arange(360) * 2 + 360) % n          # target beam k = recorded beam (2k + 360) mod 720
    np.testing.assert_allclose(out, ranges[idx])


def test_resample_scans_equals_one_at_a_time(tmp_path):
    r = [f"{1 + 0.37 * i % 7:.2f}" for i in range(180)]
    r[3] = "60"  # no return
    log = read_carmen(_write(tmp_path, _flaser(180, r=r) + "\n" + _flaser(180, ts=2000.0) + "\n"))
    many, covered = resample_scans(log, 360)
    assert covered.sum() == 180 and np.isinf(many[0, ~covered]).all()
    for i in range(len(log)):
        one, cov = resample_scan(log.reading(i), 360)
        assert cov == pytest.approx(covered.mean())
        np.testing.assert_array_equal(np.where(np.isinf(many[i]), log.layout.max_range, many[i]), one)
