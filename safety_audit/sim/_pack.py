"""Serialise many messages of one fixed layout at once: CDR (ROS 2) or ROS 1, with numpy.

The high-rate topics of a recording (IMU, odometry, GNSS, compass, thrusters) have messages
whose layout never changes: fixed frame ids, fixed-size arrays, two-element sequences. Their
bytes are a constant template with numbers at fixed offsets, so a whole topic is written as one
``(n, size)`` byte array instead of one typestore call per message. The layouts follow the
rules the typestore serialisers follow (CDR: little-endian with a 4-byte encapsulation header,
each primitive aligned to its size up to 8 from the end of that header, strings with their NUL;
ROS 1: packed, strings without NUL, a ``seq`` in every Header), and
``tests/sim/test_formats.py`` checks every packed message against the typestore's bytes.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

__all__ = ["Layout", "float64", "float64_pair", "imu", "navsat_fix", "odometry"]

_CDR_HEADER = b"\x00\x01\x00\x00"
"""CDR little-endian encapsulation, no options."""


class Layout:
    """A message layout: a byte template and the offsets of its variable fields.

    Args:
        ros_version: 2 for CDR, 1 for ROS 1 serialisation.
    """

    def __init__(self, ros_version: int) -> None:
        self.cdr = ros_version == 2
        self.template = bytearray(_CDR_HEADER if self.cdr else b"")
        self.fields: dict[str, tuple[int, np.dtype[np.generic]]] = {}

    def _align(self, size: int) -> None:
        if self.cdr:
            self.template += bytes(-(len(self.template) - len(_CDR_HEADER)) % min(size, 8))

    def value(self, name: str, fmt: str) -> None:
        """Append a variable primitive (numpy format, little-endian)."""
        dtype = np.dtype(fmt)
        self._align(dtype.itemsize)
        self.fields[name] = (len(self.template), dtype)
        self.template += bytes(dtype.itemsize)

    def const(self, fmt: str, value: float) -> None:
        """Append a constant primitive."""
        dtype = np.dtype(fmt)
        self._align(dtype.itemsize)
        self.template += np.asarray(value, dtype=dtype).tobytes()

    def zeros(self, fmt: str, count: int) -> None:
        """Append a fixed-size array of zeros."""
        dtype = np.dtype(fmt)
        self._align(dtype.itemsize)
        self.template += bytes(dtype.itemsize * count)

    def string(self, text: str) -> None:
        """Append a constant string."""
        data = text.encode() + (b"\0" if self.cdr else b"")
        self.const("<u4", len(data))
        self.template += data

    def header(self, frame_id: str) -> None:
        """Append a std_msgs/Header: ROS 1's has a ``seq``; stamps are ``sec``, ``nanosec``."""
        if not self.cdr:
            self.value("seq", "<u4")
        self.value("sec", "<i4")
        self.value("nanosec", "<u4")
        self.string(frame_id)

    def pack(self, columns: Mapping[str, npt.ArrayLike]) -> list[bytes]:
        """Serialise one message per row of ``columns`` (one array per variable field)."""
        n = len(np.asarray(columns[next(iter(self.fields))]))
        if n == 0:
            return []
        template = np.frombuffer(bytes(self.template), dtype=np.uint8)
        out = np.tile(template, (n, 1))
        for name, (offset, dtype) in self.fields.items():
            column = np.asarray(columns[name], dtype=dtype)
            values = np.ascontiguousarray(np.broadcast_to(column, n))
            out[:, offset : offset + dtype.itemsize] = values.view(np.uint8).reshape(n, -1)
        return [row.tobytes() for row in out]


def _vec(layout: Layout, prefix: str, axes: str) -> None:
    for axis in axes:
        layout.value(f"{prefix}{axis}", "<f8")


def imu(ros_version: int, frame_id: str) -> Layout:
    """sensor_msgs/Imu with zero covariances."""
    layout = Layout(ros_version)
    layout.header(frame_id)
    _vec(layout, "q", "xyzw")
    layout.zeros("<f8", 9)
    _vec(layout, "w", "xyz")
    layout.zeros("<f8", 9)
    _vec(layout, "a", "xyz")
    layout.zeros("<f8", 9)
    return layout


def odometry(ros_version: int, frame_id: str, child_frame_id: str) -> Layout:
    """nav_msgs/Odometry with zero covariances."""
    layout = Layout(ros_version)
    layout.header(frame_id)
    layout.string(child_frame_id)
    _vec(layout, "p", "xyz")
    _vec(layout, "q", "xyzw")
    layout.zeros("<f8", 36)
    _vec(layout, "v", "xyz")
    _vec(layout, "w", "xyz")
    layout.zeros("<f8", 36)
    return layout


def navsat_fix(ros_version: int, frame_id: str) -> Layout:
    """sensor_msgs/NavSatFix with service GPS, zero covariance of unknown type."""
    layout = Layout(ros_version)
    layout.header(frame_id)
    layout.value("status", "<i1")
    layout.const("<u2", 1)
    layout.value("latitude", "<f8")
    layout.value("longitude", "<f8")
    layout.value("altitude", "<f8")
    layout.zeros("<f8", 9)
    layout.const("<u1", 0)
    return layout


def float64_pair(ros_version: int) -> Layout:
    """std_msgs/Float64MultiArray with an empty layout and two values ``a``, ``b``."""
    layout = Layout(ros_version)
    layout.const("<u4", 0)  # layout.dim: an empty sequence
    layout.const("<u4", 0)  # layout.data_offset
    layout.const("<u4", 2)  # data: a sequence of two
    layout.value("a", "<f8")
    layout.value("b", "<f8")
    return layout


def float64(ros_version: int) -> Layout:
    """std_msgs/Float64."""
    layout = Layout(ros_version)
    layout.value("data", "<f8")
    return layout
