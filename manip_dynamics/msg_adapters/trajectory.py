"""trajectory_msgs/JointTrajectory ↔ numpy, lean enough for 10 000 points.

A message of N points is N Python objects with four arrays and a Duration each: one
Python-level attribute access per point and field is all this module spends on them.
Rows of float64[] fields are array.array('d') in rclpy, so a field whose rows all have one
length is joined into one (N, m) array from their bytes (no per-point numpy call), and the
reply's rows are slices of one array.array. The rows are read and written through the
generated class's slots (``_positions``, ...: what its properties read and write, an
array.array('d') each) by C-level accessors, without a Python call per point: the reply's
three fields of 10 000 points took 10.1 ms through the properties, 6.4 ms so. Where the
generated class has no such slots (another rosidl), the properties are used.
"""

import array
from collections import deque
from operator import attrgetter

import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

_FIELDS = ("positions", "velocities", "accelerations", "effort")


def _reader(cls, field):
    """Return a C-level reader of ``field`` of ``cls`` (its slot), else its property's."""
    slot = f"_{field}"
    return attrgetter(slot) if slot in cls.__slots__ else getattr(cls, field).fget


def _writer(cls, field):
    """Return a C-level writer of ``field`` of ``cls`` (its slot), else its property's."""
    slot = f"_{field}"
    return getattr(cls, slot).__set__ if slot in cls.__slots__ else getattr(cls, field).fset


_GET = {field: _reader(JointTrajectoryPoint, field) for field in _FIELDS}
_SET = {field: _writer(JointTrajectoryPoint, field) for field in _FIELDS}
_TIME = _reader(JointTrajectoryPoint, "time_from_start")
_SEC, _NANOSEC = _reader(Duration, "sec"), _reader(Duration, "nanosec")


def point_rows(points, field):
    """Return one field of every point: an (N, m) array if all rows have one length m.

    (N, 0) when no point gives it. Otherwise the list of rows (array.array), for the
    library to name the point at fault.
    """
    rows = list(map(_GET[field], points))
    lengths = set(map(len, rows))
    if lengths == {0}:
        return np.empty((len(rows), 0))  # given in no point
    if len(lengths) != 1:
        return rows
    try:  # rclpy keeps float64[] rows as array.array('d'): their bytes, joined
        data = b"".join(map(array.array.tobytes, rows))
    except TypeError:  # rows of another kind: the library reads them one by one
        return rows
    return np.frombuffer(data, dtype=np.float64).reshape(len(rows), lengths.pop())


def trajectory_fields(msg, what="trajectory"):
    """Return (joint_names, times, positions, velocities, accelerations) of a JointTrajectory.

    ``times`` (N,) [s] from time_from_start (sec + 1e-9 nanosec); each other field an
    (N, m) array when every point gives m values (m = 0: none does), else the list of the
    points' rows (some empty or of other lengths:
    :func:`manip_dynamics.trajectory.trajectory_arrays` refuses or reads them, naming the
    point). The input of ``trajectory_arrays``.

    Raises:
        ValueError: a time_from_start with sec < 0 or nanosec >= 1e9 (not a normalized,
            non-negative Duration), naming the first such point, e.g.
            "trajectory.points[4].time_from_start.nanosec: expected < 1e9, got 1500000000";
            ``what`` is the message's name in the request.

    """
    points = msg.points
    durations = list(map(_TIME, points))
    sec = np.fromiter(map(_SEC, durations), np.int64, len(points))
    nanosec = np.fromiter(map(_NANOSEC, durations), np.int64, len(points))
    for field, values, bad, expected in (("sec", sec, sec < 0, ">= 0"),
                                         ("nanosec", nanosec, nanosec >= 1_000_000_000,
                                          "< 1e9")):
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"{what}.points[{i}].time_from_start.{field}: expected "
                             f"{expected}, got {int(values[i])}")
    times = sec + 1e-9 * nanosec
    return (list(msg.joint_names), times, point_rows(points, "positions"),
            point_rows(points, "velocities"), point_rows(points, "accelerations"))


def set_point_rows(points, field, values):
    """Set ``field`` of every point to its row of ``values`` (N, m), as array.array slices."""
    N, m = values.shape
    flat = array.array("d")
    flat.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    deque(map(_SET[field], points, [flat[s:s + m] for s in range(0, N * m, m)]), 0)


def fill_trajectory(msg, joint_names, q, qd, qdd, effort, keep=()):
    """Write a checked trajectory back into its own JointTrajectory ``msg``, in chain order.

    ``joint_names`` the chain's (the new column order); q, qd, qdd, effort (N, n) in that
    order. Each point keeps its time_from_start; the fields named in ``keep`` are left as
    they are (they already hold these values in this order: given, and not reordered).
    """
    msg.joint_names = list(joint_names)
    points = msg.points
    for field, values in zip(_FIELDS, (q, qd, qdd, effort)):
        if field not in keep:
            set_point_rows(points, field, values)
    return msg


def trajectory_msg(joint_names, t, q, qd, qdd, effort):
    """Return a new JointTrajectory of N points: times t (N,) [s], each field (N, n)."""
    msg = JointTrajectory(joint_names=list(joint_names))
    points = [JointTrajectoryPoint() for _ in range(len(t))]
    for field, values in zip(_FIELDS, (q, qd, qdd, effort)):
        set_point_rows(points, field, values)
    for point, ns in zip(points, np.round(np.asarray(t) * 1e9).astype(np.int64).tolist()):
        point.time_from_start.sec, point.time_from_start.nanosec = divmod(ns, 1_000_000_000)
    msg.points = points
    return msg
