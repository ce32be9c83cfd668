"""ROS 2 messages built with ``rosbags``' type system (no ROS installation).

Types: ``trajectory_msgs/msg/JointTrajectory`` (+ ``JointTrajectoryPoint``,
``builtin_interfaces/msg/Duration``, ``std_msgs/msg/Header``), ``std_msgs/msg/Float32`` and
``hri_msgs/msg/Expression`` (ROS4HRI). The standard ones come from rosbags' ROS 2 Humble store
(identical, same RIHS01 type hashes, in Jazzy and Kilted); ``hri_msgs`` is not a core package, so
its ``Expression`` is registered from :data:`EXPRESSION_MSG`, the ``.msg`` text with the fields of
ros4hri/hri_msgs' ``msg/Expression.msg`` in their order (header, expression, valence, arousal,
confidence) and the three expression constants emoreact uses. Constants and comments are not
part of a ROS 2 type hash, so the bag's ``hri_msgs/msg/Expression`` has the upstream type's hash
and a ROS4HRI subscriber takes it.

Times: a time in seconds becomes whole nanoseconds, ``round(t * 1e9)``, split into ``sec`` and
``nanosec``; :func:`seconds_to_ns` does it for arrays so that every message of a bag rounds the
same way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from ..errors import InputError

__all__ = [
    "EXPRESSION_MSG", "EXPRESSION_TYPE", "FLOAT32_TYPE", "JOINT_TRAJECTORY_TYPE", "duration",
    "expression", "float32", "header", "joint_trajectory", "seconds_to_ns", "stamp", "typestore",
]

JOINT_TRAJECTORY_TYPE = "trajectory_msgs/msg/JointTrajectory"
FLOAT32_TYPE = "std_msgs/msg/Float32"
EXPRESSION_TYPE = "hri_msgs/msg/Expression"

#: ``hri_msgs/msg/Expression`` (ROS4HRI): a facial expression by name and on the
#: valence/arousal plane. Registered with rosbags from this text when its store lacks hri_msgs.
EXPRESSION_MSG = """\
# A facial expression, by name and on the valence/arousal plane (ROS4HRI hri_msgs/Expression).
std_msgs/Header header

string NEUTRAL="neutral"
string SAD="sad"
string HAPPY="happy"

string expression   # one of the names above
float32 valence     # -1.0 .. +1.0
float32 arousal     # -1.0 .. +1.0 (NaN: not estimated)
float32 confidence  # 0.0 .. 1.0
"""


@lru_cache(maxsize=1)
def typestore():
    """rosbags' ROS 2 Humble type store with ``hri_msgs/msg/Expression`` registered (built once).
    """
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    if EXPRESSION_TYPE not in store.types:
        store.register(get_types_from_msg(EXPRESSION_MSG, EXPRESSION_TYPE))
    return store


def seconds_to_ns(t: np.ndarray | Sequence[float] | float) -> np.ndarray:
    """Seconds to whole nanoseconds, ``round(t * 1e9)`` (int64; an array for an array).

    Raises
    ------
    InputError
        A time that is NaN, infinite or negative.
    """
    a = np.asarray(t, dtype=np.float64)
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise InputError("times must be finite and >= 0 s")
    return np.rint(a * 1e9).astype(np.int64)


def _split(ns: int) -> tuple[int, int]:
    ns = int(ns)
    return ns // 1_000_000_000, ns % 1_000_000_000


def duration(ns: int):
    """``builtin_interfaces/msg/Duration`` of ``ns`` nanoseconds."""
    sec, nsec = _split(ns)
    return typestore().types["builtin_interfaces/msg/Duration"](sec=sec, nanosec=nsec)


def stamp(ns: int):
    """``builtin_interfaces/msg/Time`` of ``ns`` nanoseconds."""
    sec, nsec = _split(ns)
    return typestore().types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)


def header(ns: int = 0, frame_id: str = ""):
    """``std_msgs/msg/Header`` stamped ``ns`` nanoseconds."""
    return typestore().types["std_msgs/msg/Header"](stamp=stamp(ns), frame_id=frame_id)


_EMPTY = np.zeros(0, dtype=np.float64)


def _rows(a: np.ndarray | None, n: int, j: int, name: str) -> np.ndarray | None:
    if a is None:
        return None
    a = np.asarray(a, dtype=np.float64)
    if a.shape != (n, j):
        raise InputError(f"{name} must be (n_points, n_joints) = ({n}, {j}), got {a.shape}")
    return a


def joint_trajectory(joint_names: Sequence[str], time_ns: np.ndarray, positions: np.ndarray, *,
                     velocities: np.ndarray | None = None,
                     accelerations: np.ndarray | None = None, frame_id: str = "",
                     stamp_ns: int = 0):
    """A ``trajectory_msgs/msg/JointTrajectory``.

    Parameters
    ----------
    joint_names : sequence of str (J,)
    time_ns : ndarray, shape (N,) int
        ``time_from_start`` of each point, ns (:func:`seconds_to_ns`).
    positions : ndarray, shape (N, J)
    velocities, accelerations : ndarray, shape (N, J), optional
        Left empty on every point when not given.
    frame_id : str
    stamp_ns : int
        ``header.stamp``; 0 means "start on receipt" to a ros2_controllers controller.

    Returns
    -------
    rosbags message object (``effort`` left empty: a position controller refuses effort)
    """
    T = typestore().types
    names = [str(n) for n in joint_names]
    time_ns = np.asarray(time_ns, dtype=np.int64)
    n, j = time_ns.shape[0], len(names)
    q = _rows(positions, n, j, "positions")
    qd = _rows(velocities, n, j, "velocities")
    qdd = _rows(accelerations, n, j, "accelerations")
    Point = T["trajectory_msgs/msg/JointTrajectoryPoint"]
    points = [Point(positions=q[i].copy(),
                    velocities=_EMPTY if qd is None else qd[i].copy(),
                    accelerations=_EMPTY if qdd is None else qdd[i].copy(),
                    effort=_EMPTY, time_from_start=duration(time_ns[i])) for i in range(n)]
    return T[JOINT_TRAJECTORY_TYPE](header=header(stamp_ns, frame_id), joint_names=names,
                                    points=points)


def float32(value: float):
    """``std_msgs/msg/Float32`` (NaN allowed: "no reading")."""
    return typestore().types[FLOAT32_TYPE](data=float(np.float32(value)))


def expression(ns: int, name: str, valence: float, confidence: float, *,
               arousal: float = math.nan, frame_id: str = ""):
    """``hri_msgs/msg/Expression`` stamped ``ns``; ``arousal`` NaN when not estimated."""
    return typestore().types[EXPRESSION_TYPE](
        header=header(ns, frame_id), expression=str(name), valence=float(np.float32(valence)),
        arousal=float(np.float32(arousal)), confidence=float(np.float32(confidence)))
