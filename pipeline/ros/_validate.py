"""The rules a ROS joint-trajectory controller enforces on a ``trajectory_msgs/JointTrajectory``
before it executes one, checked here before emoreact writes one.

The rules are those of ``joint_trajectory_controller`` (ros_controllers for ROS 1, ros2_controllers
for ROS 2), whose ``validate_trajectory_msg`` refuses the whole message when one fails:

* joint names: at least one, no name twice, each one of the controller's joints;
* points: at least one (ros2_controllers #902: an empty trajectory is refused);
* ``time_from_start`` strictly increasing from point to point (ros_controllers #145), and a valid
  duration (``sec`` ≥ 0, ``0 ≤ nanosec < 10⁹``);
* positions on every point, one per joint (ros2_controllers #1392: a velocity-only point is
  refused unless the controller integrates), velocities and accelerations empty or one per joint;
* effort empty unless the controller commands effort (a position controller refuses effort
  fields); when allowed, empty or one per joint;
* zero velocity on the last point, ``|v| <= FLT_EPSILON`` (ros2_controllers #567,
  ``allow_nonzero_velocity_at_trajectory_end = false``, the default since Jazzy);
* and, ours: every number finite (a NaN set-point is a bug, not a trajectory).

:func:`check_joint_trajectory` takes a message object with the ROS 2 fields (``rosbags``' message
classes, or rclpy's) or the ``dict`` of :func:`emoreact.pipeline.hoap3.ros_message` (ROS 1
``secs``/``nsecs`` durations).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = ["FLT_EPSILON", "check_joint_trajectory", "duration_seconds"]

#: ros2_controllers' tolerance on the last point's velocities
#: (``std::numeric_limits<float>::epsilon()``)
FLT_EPSILON = float(np.finfo(np.float32).eps)


def _field(obj: Any, *names: str) -> Any:
    """The first of ``names`` present on ``obj`` (attribute or mapping key)."""
    for name in names:
        if isinstance(obj, Mapping):
            if name in obj:
                return obj[name]
        elif hasattr(obj, name):
            return getattr(obj, name)
    raise InputError(f"JointTrajectory refused: no {names[0]!r} field in {type(obj).__name__}")


def duration_seconds(d: Any) -> tuple[int, int]:
    """``(sec, nanosec)`` of a ``builtin_interfaces/Duration`` (ROS 2 ``sec``/``nanosec`` or
    ROS 1 ``secs``/``nsecs``)."""
    return int(_field(d, "sec", "secs")), int(_field(d, "nanosec", "nsecs"))


def check_joint_trajectory(msg: Any, *, joints: Sequence[str] | None = None,
                           allow_effort: bool = False,
                           velocity_tolerance: float = FLT_EPSILON) -> None:
    """Refuse a JointTrajectory a controller would refuse (the rules are in the module doc).

    Parameters
    ----------
    msg : trajectory_msgs/msg/JointTrajectory or dict
        ``joint_names`` (J,) and ``points``, each with ``positions``, ``velocities``,
        ``accelerations``, ``effort`` (each (J,) or empty) and ``time_from_start``.
    joints : sequence of str, optional
        The controller's joints (e.g. the URDF's); every name must be one of them.
    allow_effort : bool
        The controller commands effort (otherwise a non-empty ``effort`` is refused).
    velocity_tolerance : float
        Largest ``|v|`` accepted on the last point, rad/s (ros2_controllers: FLT_EPSILON).

    Raises
    ------
    InputError
        ``JointTrajectory refused: <the first rule broken, with the point and joint>``.
    """
    names = [str(n) for n in _field(msg, "joint_names")]
    bad = "JointTrajectory refused: "
    if not names:
        raise InputError(bad + "no joint names")
    seen: set[str] = set()
    for n in names:
        if n in seen:
            raise InputError(bad + f"joint {n!r} named twice")
        seen.add(n)
    if joints is not None:
        known = set(joints)
        for n in names:
            if n not in known:
                raise InputError(bad + f"joint {n!r} is not one of the controller's joints")
    points = list(_field(msg, "points"))
    if not points:
        raise InputError(bad + "no points (an empty trajectory)")
    J = len(names)
    previous: int | None = None
    for i, p in enumerate(points):
        sec, nsec = duration_seconds(_field(p, "time_from_start"))
        if sec < 0 or not 0 <= nsec < 1_000_000_000:
            raise InputError(bad + f"point {i}: time_from_start {sec} s {nsec} ns is not a valid "
                             "duration (sec >= 0, 0 <= nanosec < 1e9)")
        t = sec * 1_000_000_000 + nsec
        if previous is not None and t <= previous:
            raise InputError(bad + f"time_from_start not strictly increasing at point {i} "
                             f"({t * 1e-9:.9f} s after {previous * 1e-9:.9f} s)")
        previous = t
        for field, required in (("positions", True), ("velocities", False),
                                ("accelerations", False), ("effort", False)):
            values = np.asarray(_field(p, field), dtype=np.float64).ravel()
            if field == "effort" and values.size and not allow_effort:
                raise InputError(bad + f"point {i} has effort values: a position/velocity "
                                 "controller refuses effort fields")
            if values.size == 0 and not required:
                continue
            if values.size != J:
                rule = ("a controller needs one position per joint on every point" if required
                        else f"{field} must be empty or one per joint")
                raise InputError(bad + f"point {i}: {values.size} {field} for {J} joints ({rule})")
            if not np.all(np.isfinite(values)):
                j = int(np.flatnonzero(~np.isfinite(values))[0])
                raise InputError(bad + f"point {i}: {field} of joint {names[j]!r} is {values[j]}")
    v = np.asarray(_field(points[-1], "velocities"), dtype=np.float64).ravel()
    if v.size and np.max(np.abs(v)) > velocity_tolerance:
        j = int(np.argmax(np.abs(v)))
        raise InputError(bad + f"the last point still moves: velocity of joint {names[j]!r} is "
                         f"{v[j]:.9g} (a controller needs zero velocity at the end)")
