"""ROS bags as scans with poses, without ROS: ROS 1 ``.bag`` and ROS 2 (sqlite3 ``.db3``, ``.mcap``).

Read with the pure-Python ``rosbags`` package. The result is the same :class:`~topomap.logs.ScanLog`
a CARMEN log gives, so ``topomap track`` treats both alike.

* **Scans**: ``sensor_msgs/LaserScan``. Beam ``i`` at ``angle_min + i · angle_increment``
  (a negative increment, a clockwise scanner, is turned round); a range outside
  ``[range_min, range_max]``, inf or NaN is no return (``+inf``). Every scan of the topic must
  have the same layout.
* **Poses**: ``geometry_msgs/PoseWithCovarianceStamped`` (``/amcl_pose``), ``PoseStamped``,
  ``nav_msgs/Odometry``, or ``/tf`` (with ``/tf_static``) chained from the map frame
  (``track.map_frame``) to the scan's ``header.frame_id``. A pose topic gives the robot's pose
  (in another frame than the map's, e.g. ``odom``, it is carried into the map frame by ``/tf``);
  the laser's offset from the robot is the static part of the ``/tf`` tree above the laser frame
  (``base_link → laser`` in ``/tf_static``), none when the bag has no ``/tf_static``.
* **Pairing**: each scan takes the pose at its header stamp: interpolated between the poses
  before and after it (position linear, yaw by the shortest angle) when both are within
  ``track.max_pose_gap_s``, else the nearest within that; a scan farther from every pose is an
  error naming the bag, the topic and the message number.
* **Topics**: with ``scan_topic``/``pose_topic`` None, the only LaserScan topic and the only
  pose-typed topic (else ``/tf``) are taken; several candidates are an error listing them.

Poses are projected to the plane: x, y and the yaw about z.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from topomap.errors import LogError
from topomap.logs import LaserLayout, ScanLog, _wrap, poses_at

__all__ = ["is_bag", "read_bag", "SCAN_TYPE", "POSE_TYPES", "TF_TYPE"]

SCAN_TYPE = "sensor_msgs/msg/LaserScan"
POSE_TYPES = (
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/PoseStamped",
    "nav_msgs/msg/Odometry",
)
TF_TYPE = "tf2_msgs/msg/TFMessage"
_BAG_SUFFIXES = (".bag", ".db3", ".mcap")


def is_bag(path):
    """True for a ``.bag``/``.db3``/``.mcap`` file or a ROS 2 bag folder (with ``metadata.yaml``)."""
    path = Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").exists()
    return path.suffix.lower() in _BAG_SUFFIXES


def _stamp(header):
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _yaw(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _compose(a, b):
    """Pose ``b`` (in the frame of pose ``a``'s child) expressed in ``a``'s parent: (N, 3) each."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.stack([a[:, 0] + c * b[:, 0] - s * b[:, 1], a[:, 1] + s * b[:, 0] + c * b[:, 1],
                     _wrap(a[:, 2] + b[:, 2])], axis=1)


class _TfTree:
    """Transforms parent → child from /tf (time series) and /tf_static (constant)."""

    def __init__(self):
        self.parent = {}   # child -> parent
        self.static = {}   # child -> bool
        self.series = {}   # child -> list of (t, x, y, yaw)

    def add(self, tf, static, where):
        parent = tf.header.frame_id.lstrip("/")
        child = tf.child_frame_id.lstrip("/")
        old = self.parent.get(child)
        if old is not None and old != parent:
            raise LogError(f"{where}: /tf gives frame '{child}' two parents, '{old}' and '{parent}'")
        self.parent[child] = parent
        self.static[child] = self.static.get(child, True) and static
        tr = tf.transform
        self.series.setdefault(child, []).append(
            (_stamp(tf.header), tr.translation.x, tr.translation.y, _yaw(tr.rotation)))

    def chain(self, top, frame):
        """Frames from ``frame`` up to ``top`` (child first), or None when not connected."""
        path = [frame]
        while path[-1] != top:
            p = self.parent.get(path[-1])
            if p is None or p in path:
                return None
            path.append(p)
        return path

    def static_offset(self, frame):
        """Pose of ``frame`` in the first frame above it joined by a moving transform: (3,)."""
        pose = np.zeros((1, 3))
        f = frame
        while f in self.parent and self.static[f]:
            pose = _compose(self._edge_const(f), pose)
            f = self.parent[f]
        return pose[0], f

    def _edge_const(self, child):
        t, x, y, yaw = self.series[child][-1]
        return np.array([[x, y, yaw]])

    def lookup(self, path, times, max_gap_s):
        """Pose of ``path[0]`` in ``path[-1]`` at each time: (N, 3), NaN rows where an edge is too far in time.

        Returns the poses and, for the first failing scan, the edge and gap (else None).
        """
        n = len(times)
        pose = np.zeros((n, 3))
        failure = None
        ok = np.ones(n, bool)
        for child in path[:-1]:
            if self.static[child]:
                edge = np.repeat(self._edge_const(child), n, axis=0)
            else:
                s = np.array(self.series[child], dtype=np.float64)
                edge, gap = poses_at(times, s[:, 0], s[:, 1:4], max_gap_s=max_gap_s)
                bad = ~np.isfinite(edge[:, 0])
                if bad.any() and failure is None:
                    i = int(np.argmax(bad & ok))
                    failure = (i, self.parent[child], child, gap[i])
                ok &= ~bad
                edge = np.where(bad[:, None], 0.0, edge)
            pose = _compose(edge, pose)
        pose[~ok] = np.nan
        return pose, failure


def _open(path):
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:  # pragma: no cover - rosbags is a dependency
        raise LogError(f"{path}: reading ROS bags needs the 'rosbags' package (pip install rosbags)") from None
    try:
        reader = AnyReader([path])
        reader.open()
    except Exception as e:  # rosbags raises many kinds on a corrupt bag; one line for the user
        msg = " ".join(str(e).split()) or type(e).__name__
        raise LogError(f"{path}: not a readable ROS bag ({msg})") from None
    return reader


def _topics(reader):
    out = {}
    for c in reader.connections:
        out.setdefault(c.topic, set()).add(c.msgtype)
    return out


def _choose(path, topics, wanted, given, what, option, allowed):
    if given is not None:
        if given not in topics:
            have = ", ".join(sorted(t for t, ty in topics.items() if ty & set(allowed))) or "none"
            raise LogError(f"{path}: no topic {given} in the bag ({what} topics: {have})")
        bad = topics[given] - set(allowed)
        if bad:
            raise LogError(f"{path}: topic {given} is {', '.join(sorted(bad))}, not {' or '.join(allowed)}")
        return given
    cands = sorted(t for t, ty in topics.items() if ty & set(wanted))
    if len(cands) == 1:
        return cands[0]
    if not cands:
        return None
    raise LogError(f"{path}: several {what} topics ({', '.join(cands)}); choose one with {option}")


def read_bag(path, *, scan_topic=None, pose_topic=None, max_pose_gap_s=0.5, map_frame="map"):
    """Scans with poses from a ROS 1 or ROS 2 bag.

    Parameters
    ----------
    path : str or Path
        ``.bag`` (ROS 1), ``.db3`` or ``.mcap`` (ROS 2 storage file), or a ROS 2 bag folder.
    scan_topic : str or None, keyword-only
        A ``sensor_msgs/LaserScan`` topic; None: the only one in the bag.
    pose_topic : str or None, keyword-only
        A PoseWithCovarianceStamped, PoseStamped or Odometry topic, or ``/tf``; None: the only
        pose-typed topic, else ``/tf``.
    max_pose_gap_s : float, keyword-only
        Largest time between a scan and the pose(s) it takes, seconds.
    map_frame : str, keyword-only
        With ``/tf``: the root the laser pose is looked up in.

    Returns
    -------
    ScanLog
        ``id_name == "message"``: ``ids`` number the messages of the scan topic from 1.

    Raises
    ------
    LogError
        ``path: …`` for an unreadable bag, a missing or ambiguous topic, a scan whose layout
        changes, a frame not connected to the map frame; ``path: message k on /scan …`` for a
        scan too far in time from every pose.
    """
    path = Path(path)
    if not path.exists():
        raise LogError(f"{path}: cannot read the bag (No such file or directory)")
    reader = _open(path)
    try:
        return _read(reader, path, scan_topic, pose_topic, max_pose_gap_s, map_frame)
    except LogError:
        raise
    except Exception as e:  # a message that does not deserialize, a truncated chunk, ...
        msg = " ".join(str(e).split()) or type(e).__name__
        raise LogError(f"{path}: not a readable ROS bag ({msg})") from None
    finally:
        try:
            reader.close()
        except Exception:  # pragma: no cover - closing a half-read bag
            pass


def _read(reader, path, scan_topic, pose_topic, max_pose_gap_s, map_frame):
    topics = _topics(reader)
    listing = ", ".join(f"{t} ({'/'.join(sorted(ty))})" for t, ty in sorted(topics.items())) or "none"
    scan_topic = _choose(path, topics, (SCAN_TYPE,), scan_topic, "LaserScan", "--scan-topic", (SCAN_TYPE,))
    if scan_topic is None:
        raise LogError(f"{path}: no sensor_msgs/LaserScan topic in the bag (topics: {listing})")
    use_tf = pose_topic is not None and pose_topic in ("/tf", "tf")
    if not use_tf:
        pose_topic = _choose(path, topics, POSE_TYPES, pose_topic, "pose", "--pose-topic", POSE_TYPES)
        if pose_topic is None:
            if not any(TF_TYPE in ty for ty in topics.values()):
                raise LogError(f"{path}: no pose in the bag: no PoseWithCovarianceStamped, PoseStamped, "
                               f"Odometry or /tf topic (topics: {listing})")
            use_tf = True
    tf_topics = [t for t, ty in topics.items() if TF_TYPE in ty]
    if use_tf and "/tf" not in topics and "tf" not in topics:
        raise LogError(f"{path}: no topic /tf in the bag (topics: {listing})")
    wanted = {scan_topic} | set(tf_topics) | ({pose_topic} if not use_tf else set())
    conns = [c for c in reader.connections if c.topic in wanted]

    scans_t, scans_r, scan_frames, lay = [], [], set(), None
    pose_t, pose_xyt, pose_frames = [], [], set()
    tree = _TfTree()
    k = 0
    for conn, bag_t, raw in reader.messages(connections=conns):
        msg = reader.deserialize(raw, conn.msgtype)
        if conn.topic == scan_topic:
            k += 1
            where = f"{path}: message {k} on {scan_topic}"
            r = np.asarray(msg.ranges, dtype=np.float32)
            n, a0, inc = len(r), float(msg.angle_min), float(msg.angle_increment)
            if n == 0 or not (math.isfinite(a0) and math.isfinite(inc)) or inc == 0:
                raise LogError(f"{where}: LaserScan has {n} ranges, angle_min {a0:g}, angle_increment {inc:g}")
            if inc < 0:  # clockwise scanner: the same beams counter-clockwise
                a0, inc, r = a0 + (n - 1) * inc, -inc, r[::-1]
            if (n - 1) * inc > 2 * math.pi + 1e-6:
                raise LogError(f"{where}: LaserScan of {n} ranges at {math.degrees(inc):g}° spans more than 360°")
            lo, hi = float(msg.range_min), float(msg.range_max)
            if lay is None:
                lay = LaserLayout(n_beams=n, start_angle=a0, angular_resolution=inc,
                                  max_range=hi, min_range=lo)
            elif n != lay.n_beams or abs(a0 - lay.start_angle) > 1e-6 or abs(inc - lay.angular_resolution) > 1e-9:
                raise LogError(f"{where}: LaserScan layout {n} beams at {math.degrees(inc):.4g}° from "
                               f"{math.degrees(a0):.4g}° differs from the first message's ({lay.describe()})")
            bad = ~np.isfinite(r) | (r < lo) | (r > hi)
            scans_r.append(np.where(bad, np.float32(np.inf), r))
            t = _stamp(msg.header)
            scans_t.append(t if t > 0 else bag_t * 1e-9)
            scan_frames.add(msg.header.frame_id.lstrip("/"))
        elif conn.msgtype == TF_TYPE:
            static = conn.topic.rstrip("/").endswith("tf_static")
            for tf in msg.transforms:
                tree.add(tf, static, f"{path}: {conn.topic}")
        else:
            p = msg.pose.pose if conn.msgtype != "geometry_msgs/msg/PoseStamped" else msg.pose
            t = _stamp(msg.header)
            pose_t.append(t if t > 0 else bag_t * 1e-9)
            pose_xyt.append((p.position.x, p.position.y, _yaw(p.orientation)))
            pose_frames.add(msg.header.frame_id.lstrip("/"))
    if not scans_r:
        raise LogError(f"{path}: topic {scan_topic} has no messages")
    ranges = np.stack(scans_r)
    times = np.asarray(scans_t, dtype=np.float64)
    ids = np.arange(1, len(times) + 1, dtype=np.int64)
    laser_frame = sorted(scan_frames)[0] if scan_frames else ""
    if len(scan_frames) > 1:
        raise LogError(f"{path}: {scan_topic} comes from several frames ({', '.join(sorted(scan_frames))})")
    notes = []

    def too_far(i, gap, what):
        raise LogError(f"{path}: message {ids[i]} on {scan_topic} at t = {times[i]:.3f} s is {gap:.3g} s from "
                       f"the nearest {what} (more than track.max_pose_gap_s = {max_pose_gap_s:g} s)")

    if use_tf:
        frames = set(tree.parent) | set(tree.parent.values())
        chain = tree.chain(map_frame, laser_frame)
        if chain is None:
            raise LogError(f"{path}: /tf has no chain of transforms from '{map_frame}' to the laser frame "
                           f"'{laser_frame}' (frames: {', '.join(sorted(frames)) or 'none'}; "
                           "the map frame is track.map_frame)")
        poses, failure = tree.lookup(chain, times, max_pose_gap_s)
        if failure is not None:
            i, parent, child, gap = failure
            too_far(i, gap, f"/tf {parent} → {child}")
        robot = poses.copy()
        pose_source = f"/tf {map_frame} → {laser_frame}"
    else:
        if not pose_t:
            raise LogError(f"{path}: topic {pose_topic} has no messages")
        robot, gap = poses_at(times, pose_t, pose_xyt, max_gap_s=max_pose_gap_s)
        bad = ~np.isfinite(robot[:, 0])
        if bad.any():
            i = int(np.argmax(bad))
            too_far(i, gap[i], f"pose on {pose_topic}")
        other = sorted(pose_frames - {map_frame})
        chain = tree.chain(map_frame, other[0]) if len(other) == 1 else None
        if chain is not None:  # e.g. /odom in 'odom', and /tf has map → odom: poses into the map frame
            frame_pose, failure = tree.lookup(chain, times, max_pose_gap_s)
            if failure is not None:
                i, parent, child, gap = failure
                too_far(i, gap, f"/tf {parent} → {child}")
            robot = _compose(frame_pose, robot)
        elif other:
            notes.append(f"poses on {pose_topic} are in frame {', '.join(other)}, not {map_frame}, "
                         f"and /tf does not connect them")
        offset, _base = tree.static_offset(laser_frame) if laser_frame in tree.parent else (np.zeros(3), None)
        if laser_frame not in tree.parent:
            notes.append(f"no /tf_static for the laser frame '{laser_frame}': the laser taken at the robot's pose")
        poses = _compose(robot, np.repeat(offset[None, :], len(robot), axis=0))
        pose_source = pose_topic
    return ScanLog(source=str(path), kind="LaserScan", layout=lay, ranges=ranges, poses=poses,
                   robot_poses=robot, timestamps=times, ids=ids, id_name="message", topic=scan_topic,
                   pose_source=pose_source, notes=tuple(notes))
