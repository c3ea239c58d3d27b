"""Real ROS bags for the tests, written with rosbags' own writers (ROS 1 .bag, ROS 2 sqlite3 and mcap)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

FORMATS = ("ros1", "sqlite3", "mcap")


class Bag:
    """Collect messages, then :meth:`write` them in time order to ``path`` in one of FORMATS.

    ``path`` for ros1 is the ``.bag`` file; for ROS 2 a folder (``metadata.yaml`` + storage file).
    """

    def __init__(self, fmt):
        assert fmt in FORMATS
        self.fmt = fmt
        self.ts = get_typestore(Stores.ROS1_NOETIC if fmt == "ros1" else Stores.ROS2_HUMBLE)
        if "tf2_msgs/msg/TFMessage" not in self.ts.types:  # rosbags' noetic store lacks tf2_msgs
            self.ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                                "tf2_msgs/msg/TFMessage"))
        self.T = self.ts.types
        self.items = []  # (bag_time_ns, topic, msgtype, msg)

    def _header(self, t, frame):
        Header, Time = self.T["std_msgs/msg/Header"], self.T["builtin_interfaces/msg/Time"]
        sec = math.floor(t)
        extra = {"seq": 0} if "seq" in Header.__dataclass_fields__ else {}
        return Header(stamp=Time(sec=sec, nanosec=int(round((t - sec) * 1e9))), frame_id=frame, **extra)

    def _pose(self, x, y, yaw):
        P, Pt, Q = self.T["geometry_msgs/msg/Pose"], self.T["geometry_msgs/msg/Point"], self.T["geometry_msgs/msg/Quaternion"]
        return P(position=Pt(x=float(x), y=float(y), z=0.0),
                 orientation=Q(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))

    def scan(self, t, ranges, *, topic="/scan", a0=-math.pi / 2, inc=math.pi / 180, frame="laser",
             rmin=0.05, rmax=30.0):
        r = np.asarray(ranges, dtype=np.float32)
        msg = self.T["sensor_msgs/msg/LaserScan"](
            header=self._header(t, frame), angle_min=a0, angle_max=a0 + inc * (len(r) - 1),
            angle_increment=inc, time_increment=0.0, scan_time=0.1, range_min=rmin, range_max=rmax,
            ranges=r, intensities=np.zeros(0, np.float32))
        self.items.append((t, topic, msg))

    def pose(self, t, x, y, yaw, *, topic="/amcl_pose", kind="PoseWithCovarianceStamped", frame="map"):
        T = self.T
        if kind == "PoseWithCovarianceStamped":
            msg = T["geometry_msgs/msg/PoseWithCovarianceStamped"](
                header=self._header(t, frame),
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=self._pose(x, y, yaw), covariance=np.zeros(36)))
        elif kind == "PoseStamped":
            msg = T["geometry_msgs/msg/PoseStamped"](header=self._header(t, frame), pose=self._pose(x, y, yaw))
        else:
            V3, Tw = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Twist"]
            zero = V3(x=0.0, y=0.0, z=0.0)
            msg = T["nav_msgs/msg/Odometry"](
                header=self._header(t, frame), child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=self._pose(x, y, yaw), covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=Tw(linear=zero, angular=zero),
                                                                 covariance=np.zeros(36)))
        self.items.append((t, topic, msg))

    def tf(self, t, parent, child, x, y, yaw, *, static=False):
        T = self.T
        tr = T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=0.1),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))
        ts = T["geometry_msgs/msg/TransformStamped"](header=self._header(t, parent), child_frame_id=child, transform=tr)
        self.items.append((t, "/tf_static" if static else "/tf", T["tf2_msgs/msg/TFMessage"](transforms=[ts])))

    def write(self, path):
        path = Path(path)
        if self.fmt == "ros1":
            writer, ser = Writer1(path), self.ts.serialize_ros1
        else:
            plugin = StoragePlugin.MCAP if self.fmt == "mcap" else StoragePlugin.SQLITE3
            writer, ser = Writer2(path, version=9, storage_plugin=plugin), self.ts.serialize_cdr
        with writer:
            conns = {}
            for t, topic, msg in sorted(self.items, key=lambda it: it[0]):
                if topic not in conns:
                    conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=self.ts)
                writer.write(conns[topic], int(round(t * 1e9)), ser(msg, msg.__msgtype__))
        return path


def bag_path(folder, fmt, stem="run"):
    """Where :meth:`Bag.write` should put a bag of format ``fmt``."""
    return Path(folder) / (f"{stem}.bag" if fmt == "ros1" else stem)


def storage_file(path, fmt):
    """The single storage file inside a ROS 2 bag folder (``.db3``/``.mcap``), or the ``.bag``."""
    path = Path(path)
    if fmt == "ros1":
        return path
    return next(path.glob("*.mcap" if fmt == "mcap" else "*.db3"))
