"""Tests of topomap.bags on real bags written by rosbags' writers: ROS 1, ROS 2 sqlite3 and mcap."""

import math

import numpy as np
import pytest

from tests.bagwriter import FORMATS, Bag, bag_path, storage_file
from topomap.bags import read_bag
from topomap.cli import main
from topomap.errors import LogError
from topomap.logs import recording_kind

DEG = math.pi / 180


def _simple(fmt, folder, *, n=6, gap=0.0):
    """Poses every 0.2 s from t = 10 s; a 181-beam scan 0.05 s after each."""
    b = Bag(fmt)
    for i in range(n):
        t = 10 + 0.2 * i
        b.pose(t + (gap if i == n - 1 else 0.0), 1.0 + 0.1 * i, 2.0, 0.1 * i)
        b.scan(t + 0.05, np.full(181, 2.0 + i))
    return b.write(bag_path(folder, fmt))


@pytest.mark.parametrize("fmt", FORMATS)
def test_bag_scans_and_interpolated_poses(tmp_path, fmt):
    path = _simple(fmt, tmp_path)
    assert recording_kind(path) == "bag" and recording_kind(storage_file(path, fmt)) == "bag"
    for p in (path, storage_file(path, fmt)):
        log = read_bag(p)
        assert log.kind == "LaserScan" and log.topic == "/scan" and log.pose_source == "/amcl_pose"
        assert len(log) == 6 and log.ids.tolist() == [1, 2, 3, 4, 5, 6]
        lay = log.layout
        assert lay.n_beams == 181 and lay.start_angle == pytest.approx(-math.pi / 2)
        assert lay.angular_resolution == pytest.approx(DEG) and lay.max_range == pytest.approx(30.0)
        np.testing.assert_allclose(log.timestamps, 10.05 + 0.2 * np.arange(6), atol=1e-9)
        np.testing.assert_array_equal(log.ranges[:, 0], np.float32(2.0 + np.arange(6)))
        # between two poses, a quarter of the way: x and yaw interpolated
        np.testing.assert_allclose(log.poses[:5, 0], 1.025 + 0.1 * np.arange(5), atol=1e-9)
        np.testing.assert_allclose(log.poses[:5, 2], 0.025 + 0.1 * np.arange(5), atol=1e-9)
        # the last scan is after the last pose (0.05 s): the nearest pose
        np.testing.assert_allclose(log.poses[5], [1.5, 2.0, 0.5], atol=1e-12)
        assert log.where(2) == f"{p}: message 3 on /scan"


def test_laserscan_limits_and_clockwise_order(tmp_path):
    b = Bag("ros1")
    b.pose(1.0, 0, 0, 0)
    b.scan(1.0, [1.0, 0.01, 40.0, np.inf, np.nan, 3.0], a0=math.pi / 4, inc=-math.pi / 20, rmin=0.1, rmax=30.0)
    log = read_bag(b.write(tmp_path / "cw.bag"))
    # clockwise from +45°: the same beams counter-clockwise from +45° - 5 · 9° = 0°
    assert log.layout.start_angle == pytest.approx(0.0, abs=1e-6)
    assert log.layout.angular_resolution == pytest.approx(math.pi / 20)
    inf = np.inf
    np.testing.assert_array_equal(log.ranges[0], np.float32([3.0, inf, inf, inf, inf, 1.0]))


@pytest.mark.parametrize("fmt", ["ros1", "mcap"])
def test_tf_chain_from_map_to_laser(tmp_path, fmt):
    b = Bag(fmt)
    b.tf(0.0, "base_link", "laser", 0.2, 0.0, 0.0, static=True)
    for i in range(11):
        t = 10 + 0.1 * i
        b.tf(t, "map", "odom", 1.0, 0.0, math.pi / 2)           # odom turned 90° in the map
        b.tf(t, "odom", "base_link", 0.1 * i, 0.0, 0.0)         # driving along odom's x
    b.scan(10.5, np.full(5, 1.0), inc=DEG)
    b.scan(10.25, np.full(5, 1.0), inc=DEG)
    log = read_bag(b.write(bag_path(tmp_path, fmt)))
    assert log.pose_source == "/tf map → laser"
    # in time order: base_link at x = 0.25 (interpolated), then 0.5 in odom, the laser 0.2 m
    # ahead; odom at (1, 0) turned 90° in the map
    np.testing.assert_allclose(log.timestamps, [10.25, 10.5])
    np.testing.assert_allclose(log.poses[0], [1.0, 0.45, math.pi / 2], atol=1e-9)
    np.testing.assert_allclose(log.poses[1], [1.0, 0.7, math.pi / 2], atol=1e-9)


def test_pose_topic_with_static_laser_offset_and_other_pose_types(tmp_path):
    for kind in ("PoseStamped", "Odometry"):
        b = Bag("sqlite3")
        b.tf(0.0, "base_link", "laser", 0.3, 0.1, math.pi, static=True)
        b.pose(5.0, 2.0, 3.0, math.pi / 2, topic="/robot_pose", kind=kind)
        b.scan(5.0, np.full(5, 1.0))
        log = read_bag(b.write(tmp_path / kind))
        assert log.pose_source == "/robot_pose" and log.notes == ()
        np.testing.assert_allclose(log.robot_poses[0], [2.0, 3.0, math.pi / 2], atol=1e-12)
        # laser 0.3 m ahead, 0.1 m left of a robot facing +y, turned round
        np.testing.assert_allclose(log.poses[0], [2.0 - 0.1, 3.3, -math.pi / 2], atol=1e-12)


def test_topic_choice_and_its_errors(tmp_path):
    b = Bag("ros1")
    for t in (1.0, 1.2):
        b.pose(t, 0, 0, 0)
        b.pose(t, 0, 0, 0, topic="/odom", kind="Odometry", frame="odom")
        b.scan(t, np.ones(4), topic="/front_scan")
        b.scan(t, np.ones(8), topic="/rear_scan")
    p = b.write(tmp_path / "two.bag")
    with pytest.raises(LogError, match=r"two\.bag: several LaserScan topics \(/front_scan, /rear_scan\); "
                                       r"choose one with --scan-topic"):
        read_bag(p)
    with pytest.raises(LogError, match=r"several pose topics \(/amcl_pose, /odom\); choose one with --pose-topic"):
        read_bag(p, scan_topic="/rear_scan")
    log = read_bag(p, scan_topic="/rear_scan", pose_topic="/amcl_pose")
    assert log.layout.n_beams == 8 and len(log) == 2
    odom = read_bag(p, scan_topic="/rear_scan", pose_topic="/odom")
    assert any("frame odom, not map, and /tf does not connect them" in n for n in odom.notes)
    with pytest.raises(LogError, match=r"two\.bag: no topic /scan in the bag \(LaserScan topics: /front_scan, /rear_scan\)"):
        read_bag(p, scan_topic="/scan")
    with pytest.raises(LogError, match=r"topic /odom is nav_msgs/msg/Odometry, not sensor_msgs/msg/LaserScan"):
        read_bag(p, scan_topic="/odom")
    with pytest.raises(LogError, match=r"no topic /tf in the bag"):
        read_bag(p, scan_topic="/rear_scan", pose_topic="/tf")


def test_odometry_in_the_odom_frame_is_carried_into_the_map_by_tf(tmp_path):
    b = Bag("sqlite3")
    for i in range(5):
        t = 1.0 + 0.1 * i
        b.tf(t, "map", "odom", 2.0, 1.0, math.pi / 2)
        b.pose(t, 0.1 * i, 0.0, 0.0, topic="/odom", kind="Odometry", frame="odom")
    b.scan(1.2, np.ones(4))
    log = read_bag(b.write(tmp_path / "odom"))
    assert log.pose_source == "/odom" and not any("not map" in n for n in log.notes)
    np.testing.assert_allclose(log.robot_poses[0], [2.0, 1.2, math.pi / 2], atol=1e-9)


def test_bag_without_poses_or_scans(tmp_path):
    b = Bag("ros1")
    b.scan(1.0, np.ones(4))
    with pytest.raises(LogError, match=r"noposes\.bag: no pose in the bag: no PoseWithCovarianceStamped, "
                                       r"PoseStamped, Odometry or /tf topic \(topics: /scan"):
        read_bag(b.write(tmp_path / "noposes.bag"))
    b = Bag("ros1")
    b.pose(1.0, 0, 0, 0)
    with pytest.raises(LogError, match=r"noscans\.bag: no sensor_msgs/LaserScan topic in the bag"):
        read_bag(b.write(tmp_path / "noscans.bag"))


def test_pose_too_far_in_time_names_the_message(tmp_path):
    b = Bag("mcap")
    for i in range(3):
        b.pose(10 + i, 0, 0, 0)
        b.scan(10 + i, np.ones(4))
    b.scan(14.0, np.ones(4))
    p = b.write(tmp_path / "late")
    with pytest.raises(LogError, match=r"late: message 4 on /scan at t = 14\.000 s is 2 s from the nearest pose "
                                       r"on /amcl_pose \(more than track\.max_pose_gap_s = 0\.5 s\)"):
        read_bag(p)
    assert len(read_bag(p, max_pose_gap_s=2.0)) == 4
    # the same with /tf: the edge that is missing is named
    b = Bag("ros1")
    b.tf(1.0, "map", "laser", 0, 0, 0)
    b.scan(1.0, np.ones(4))
    b.scan(3.0, np.ones(4))
    with pytest.raises(LogError, match=r"message 2 on /scan at t = 3\.000 s is 2 s from the nearest /tf map → laser"):
        read_bag(b.write(tmp_path / "tf.bag"))
    with pytest.raises(LogError, match=r"/tf has no chain of transforms from 'world' to the laser frame 'laser'"):
        read_bag(tmp_path / "tf.bag", map_frame="world")


def test_scan_layout_must_not_change(tmp_path):
    b = Bag("ros1")
    b.pose(1.0, 0, 0, 0)
    b.scan(1.0, np.ones(4))
    b.scan(1.1, np.ones(5))
    with pytest.raises(LogError, match=r"message 2 on /scan: LaserScan layout 5 beams at 1° from -90° differs"):
        read_bag(b.write(tmp_path / "change.bag"))


@pytest.mark.parametrize("name, data", [
    ("garbage.bag", b"#ROSBAG V2.0\n" + bytes(range(256)) * 4),
    ("empty.bag", b""),
    ("garbage.db3", b"SQLite format 3\x00" + b"\x01" * 200),
    ("garbage.mcap", b"\x89MCAP0\r\n" + b"\x00" * 100),
])
def test_unreadable_bags(tmp_path, name, data):
    p = tmp_path / name
    p.write_bytes(data)
    with pytest.raises(LogError, match=rf"{name}: not a readable ROS bag \("):
        read_bag(p)


# --------------------------------------------------------------------------- through the CLI


def _carmen_and_bag(folder, building_dir, fmt):
    """The same 360° scans and poses as a CARMEN ROBOTLASER1 log and as a bag, in synth_000."""
    from topomap.grid import load_map
    from topomap.raycast import cast_scans

    grid = load_map(building_dir / "synth_000.yaml")
    free = np.argwhere(grid.free)
    rng = np.random.default_rng(7)
    cells = free[rng.choice(len(free), 25, replace=False)]
    ranges = cast_scans(grid.blocking(unknown_blocks=True), cells[:, 0], cells[:, 1],
                        resolution=grid.resolution, n_beams=360, max_range=30.0)
    ranges = np.round(ranges, 2)
    x, y = grid.cell_to_world(cells[:, 0].astype(float), cells[:, 1].astype(float))
    yaw = rng.uniform(-math.pi, math.pi, len(cells)).tolist()
    x, y = np.asarray(x).tolist(), np.asarray(y).tolist()
    inc = 2 * math.pi / 360
    lines = []
    b = Bag(fmt)
    for i in range(len(cells)):
        t = 100.0 + 0.5 * i
        rs = " ".join(f"{v:.2f}" for v in ranges[i])
        lines.append(f"ROBOTLASER1 0 0 {2 * math.pi - inc!r} {inc!r} 81.92 0.01 0 360 {rs} 0 "
                     f"{x[i]!r} {y[i]!r} {yaw[i]!r} {x[i]!r} {y[i]!r} {yaw[i]!r} 0 0 0 0 0 {t!r} host 0")
        b.scan(t, ranges[i], a0=0.0, inc=inc, rmin=0.0, rmax=81.92)
        b.pose(t, x[i], y[i], yaw[i])
    log = folder / "run.clf"
    log.write_text("\n".join(lines) + "\n")
    return log, b.write(bag_path(folder, fmt))


@pytest.mark.parametrize("fmt", FORMATS)
def test_carmen_and_bag_give_the_same_labels(tmp_path, building_dir, tiny_model_path, fmt, capsys):
    log, bag = _carmen_and_bag(tmp_path, building_dir, fmt)
    outs = []
    for rec in (log, bag):
        out = tmp_path / f"{rec.stem}_{rec.suffix[1:] or 'dir'}.csv"
        assert main(["track", str(building_dir / "synth_000.yaml"), str(rec), "--model", str(tiny_model_path),
                     "-o", str(out), "-q"]) == 0
        outs.append(out.read_text())
    assert outs[0] == outs[1]
    rows = outs[0].splitlines()
    assert len(rows) == 26 and rows[0].startswith("x,y,raw_label,hmm_label")
    # and the labels are those of the same scans simulated at those poses (a CSV of the poses)
    poses = tmp_path / "poses.csv"
    poses.write_text("x,y\n" + "\n".join(",".join(r.split(",")[:2]) for r in rows[1:]) + "\n")
    out = tmp_path / "sim.csv"
    assert main(["track", str(building_dir / "synth_000.yaml"), str(poses), "--model", str(tiny_model_path),
                 "-o", str(out), "-q"]) == 0
    same = [a.split(",")[2] == b.split(",")[2] for a, b in zip(rows[1:], out.read_text().splitlines()[1:])]
    assert np.mean(same) >= 0.9  # ranges rounded to cm, poses to 0.1 mm: nearly always the same class


def test_track_bag_errors_are_one_line(tmp_path, building_dir, tiny_model_path, capsys):
    _log, bag = _carmen_and_bag(tmp_path, building_dir, "ros1")
    out = tmp_path / "out.csv"
    base = ["track", str(building_dir / "synth_000.yaml"), str(bag), "--model", str(tiny_model_path), "-o", str(out)]
    capsys.readouterr()
    assert main(base + ["--scan-topic", "/nope"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith("run.bag: no topic /nope in the bag (LaserScan topics: /scan)")
    assert main(base + ["--set", "track.max_pose_gap_s=-1"]) == 2
    capsys.readouterr()
    assert not out.exists()
    assert main(["track", str(building_dir / "synth_000.yaml"), str(_log), "--model", str(tiny_model_path),
                 "--scan-topic", "/scan"]) == 2
    assert "are for ROS bags" in capsys.readouterr().err
