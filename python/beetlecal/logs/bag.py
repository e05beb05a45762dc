"""ROS1 and ROS2 bags (sqlite3 and MCAP storage) of ``sensor_msgs/Imu`` and
``sensor_msgs/MagneticField`` through ``rosbags`` (the optional ``ros`` extra, imported only here):
``linear_acceleration`` is the accelerometer, ``angular_velocity`` the gyroscope,
``magnetic_field`` the magnetometer (tesla, read as microtesla), ``header.stamp`` the time (s)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .._imports import held_import

__all__ = ["BAG_SUFFIXES", "is_bag", "read_bag"]

#: File suffixes read as bags (a folder holding ``metadata.yaml`` is a ROS2 bag too).
BAG_SUFFIXES: tuple[str, ...] = (".bag", ".db3", ".mcap")
_IMU_TYPES = ("sensor_msgs/msg/Imu", "sensor_msgs/Imu")
_MAG_TYPES = ("sensor_msgs/msg/MagneticField", "sensor_msgs/MagneticField")
#: sensor_msgs/MagneticField is in tesla; the log's magnetometer columns are in microtesla.
_MICROTESLA_PER_TESLA = 1e6


def is_bag(path: str) -> bool:
    """A ROS bag: a ``.bag``/``.db3``/``.mcap`` file or a folder with ``metadata.yaml``."""
    if os.path.isdir(path):
        return os.path.isfile(os.path.join(path, "metadata.yaml"))
    return path.lower().endswith(BAG_SUFFIXES)


def _open(path: str) -> Any:
    needed = f"path: {path!r} is a ROS bag; reading it needs rosbags (pip install 'beetlecal[ros]')"
    try:
        highlevel, typesys = held_import("rosbags.highlevel"), held_import("rosbags.typesys")
    except ImportError:
        raise ImportError(needed) from None
    p = Path(path)
    if p.suffix.lower() in (".db3", ".mcap") and (p.parent / "metadata.yaml").is_file():
        p = p.parent  # a ROS2 bag's storage file: open its folder
    if not p.exists():
        raise FileNotFoundError(2, "ROS bag not found", path)
    return highlevel.AnyReader([p], default_typestore=typesys.get_typestore(typesys.Stores.ROS2_HUMBLE))


def _connections(reader: Any, topic: str | None, path: str) -> tuple[list[Any], list[Any]]:
    """(Imu connections, MagneticField connections) of the one topic of each kind (or ``topic``)."""
    imu = [c for c in reader.connections if c.msgtype in _IMU_TYPES]
    mag = [c for c in reader.connections if c.msgtype in _MAG_TYPES]
    if topic is not None:
        imu, mag = [c for c in imu if c.topic == topic], [c for c in mag if c.topic == topic]
    kinds = [sorted({c.topic for c in conns}) for conns in (imu, mag)]
    if any(len(t) > 1 for t in kinds) or not any(kinds):
        have = sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})
        want = (
            f"topic {topic!r} of type sensor_msgs/Imu or sensor_msgs/MagneticField"
            if topic
            else "one sensor_msgs/Imu and/or one sensor_msgs/MagneticField topic"
        )
        raise ValueError(f"topic: {path!r} has {have}, expected {want}" + ("" if topic else "; pass topic=..."))
    return imu, mag


def _rows(reader: Any, conns: list[Any], fields: tuple[str, ...]) -> Any:
    """(stamp in s, then x, y, z of each field) of the messages, in stamp order."""
    rows = []
    for conn, _, raw in reader.messages(connections=conns):
        m = reader.deserialize(raw, conn.msgtype)
        row = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec]
        for name in fields:
            v = getattr(m, name)
            row += [v.x, v.y, v.z]
        rows.append(row)
    data = np.array(rows, dtype=np.float64).reshape(len(rows), 1 + 3 * len(fields))
    return data[np.argsort(data[:, 0], kind="stable")]


def read_bag(
    path: str,
    *,
    topic: str | None = None,
    rate_hz: float | None = None,
    unit: str | None = None,
    mag_unit: str | None = None,
    bad_rows: str = "raise",
    gyro_unit: str | None = None,
) -> Any:
    """A :class:`~beetlecal.LogData` of the bag's ``sensor_msgs/Imu`` messages and/or its
    ``sensor_msgs/MagneticField`` ones (in stamp order; tesla, read as microtesla). A bag with
    both has them in one log only when their stamps match; otherwise the IMU's is read, with a
    warning naming the magnetometer's topic to pass. ``bad_rows="skip"`` drops messages with a
    non-finite value (a driver's dropped reading) as a gap, as for a text log."""
    import warnings

    from .io import _log_from_table, _Table

    with _open(path) as reader:
        imu_conns, mag_conns = _connections(reader, topic, path)
        imu = _rows(reader, imu_conns, ("linear_acceleration", "angular_velocity")) if imu_conns else None
        mag = _rows(reader, mag_conns, ("magnetic_field",)) if mag_conns else None
    for data, conns, what in ((imu, imu_conns, "sensor_msgs/Imu"), (mag, mag_conns, "sensor_msgs/MagneticField")):
        if data is not None and not len(data):
            raise ValueError(f"path: {path!r} has no {what} messages on {conns[0].topic!r}")
    names, blocks = ["t"], []
    if imu is not None:
        names += ["acc_x", "acc_y", "acc_z", "gyr_x (rad/s)", "gyr_y (rad/s)", "gyr_z (rad/s)"]  # REP 103 units
        blocks.append(imu)
    if mag is not None and imu is not None and (len(mag) != len(imu) or np.any(mag[:, 0] != imu[:, 0])):
        warnings.warn(
            f"{path!r}: the magnetometer topic {mag_conns[0].topic!r} is not stamped as the IMU's; read "
            f"the IMU's {imu_conns[0].topic!r} (pass topic={mag_conns[0].topic!r} for the magnetometer)",
            UserWarning,
            stacklevel=3,
        )
        mag = None
    if mag is not None:
        mag[:, 1:] *= _MICROTESLA_PER_TESLA
        names += ["mag_x (uT)", "mag_y (uT)", "mag_z (uT)"]
        blocks.append(mag)
    data = np.column_stack([blocks[0][:, :1]] + [b[:, 1:] for b in blocks])
    table = _Table(names, [data[:, j] for j in range(data.shape[1])], str(path), skip_bad=bad_rows == "skip")
    return _log_from_table(table, None, "auto", "s", rate_hz, unit, mag_unit, gyro_unit)
