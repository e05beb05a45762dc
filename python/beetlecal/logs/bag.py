"""ROS1 and ROS2 bags (sqlite3 and MCAP storage) of ``sensor_msgs/Imu`` through ``rosbags``
(the optional ``ros`` extra, imported only here): ``linear_acceleration`` is the accelerometer,
``angular_velocity`` the gyroscope, ``header.stamp`` the time (seconds)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["BAG_SUFFIXES", "is_bag", "read_bag"]

#: File suffixes read as bags (a folder holding ``metadata.yaml`` is a ROS2 bag too).
BAG_SUFFIXES: tuple[str, ...] = (".bag", ".db3", ".mcap")
_IMU_TYPES = ("sensor_msgs/msg/Imu", "sensor_msgs/Imu")


def is_bag(path: str) -> bool:
    """A ROS bag: a ``.bag``/``.db3``/``.mcap`` file or a folder with ``metadata.yaml``."""
    if os.path.isdir(path):
        return os.path.isfile(os.path.join(path, "metadata.yaml"))
    return path.lower().endswith(BAG_SUFFIXES)


def _open(path: str) -> Any:
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise ImportError(
            f"path: {path!r} is a ROS bag; reading it needs rosbags (pip install 'beetlecal[ros]')"
        ) from None
    p = Path(path)
    if p.suffix.lower() in (".db3", ".mcap") and (p.parent / "metadata.yaml").is_file():
        p = p.parent  # a ROS2 bag's storage file: open its folder
    if not p.exists():
        raise FileNotFoundError(2, "ROS bag not found", path)
    return AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE))


def _imu_connections(reader: Any, topic: str | None, path: str) -> list[Any]:
    imu = [c for c in reader.connections if c.msgtype in _IMU_TYPES]
    if topic is not None:
        imu = [c for c in imu if c.topic == topic]
    topics = sorted({c.topic for c in imu})
    if len(topics) != 1:
        have = sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})
        want = f"topic {topic!r} of type sensor_msgs/Imu" if topic else "exactly one sensor_msgs/Imu topic"
        raise ValueError(f"topic: {path!r} has {have}, expected {want}" + ("" if topic else "; pass topic=..."))
    return imu


def read_bag(path: str, *, topic: str | None = None, rate_hz: float | None = None, unit: str | None = None) -> Any:
    """A :class:`~beetlecal.LogData` of the bag's ``sensor_msgs/Imu`` messages (in stamp order)."""
    from .io import _log_from_table, _Table

    with _open(path) as reader:
        conns = _imu_connections(reader, topic, path)
        rows = []
        for conn, _, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, conn.msgtype)
            a, w = m.linear_acceleration, m.angular_velocity
            rows.append((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, a.x, a.y, a.z, w.x, w.y, w.z))
    if not rows:
        raise ValueError(f"path: {path!r} has no sensor_msgs/Imu messages on {conns[0].topic!r}")
    data = np.array(rows, dtype=np.float64)
    data = data[np.argsort(data[:, 0], kind="stable")]
    names = ["t", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"]
    table = _Table(names, [data[:, j] for j in range(7)], str(path))
    return _log_from_table(table, None, "auto", "s", rate_hz, unit)
