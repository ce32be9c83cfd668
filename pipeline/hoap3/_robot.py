"""The HOAP-3 upper body as an explicit workspace: model, data, limits and the RNEA thread pool.

Pinocchio splits a robot into a constant ``Model`` and a ``Data`` workspace the algorithms write
into; :class:`Robot` holds both, the limits read from the URDF and the ``ModelPool`` of
``rneaInParallel``, built once by :func:`load_robot`. Every function here that computes with the
robot takes that object, so two robots never share a buffer and nothing is cached behind the
caller's back.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..config import resource_path
from ..errors import ConfigError, InputError

__all__ = [
    "Limits",
    "ROBOT_URDF",
    "Robot",
    "arm_joint_indices",
    "head_joint_indices",
    "inverse_dynamics",
    "joint_limits",
    "joint_names",
    "load_robot",
    "urdf_path",
]

ROBOT_URDF = ("robots", "hoap3_upper.urdf")


def urdf_path(urdf: str | Path | None) -> Path:
    """The URDF file ``urdf`` (None or ``""``: the packaged HOAP-3 model), which must exist."""
    if urdf is None or str(urdf) == "":
        return resource_path(*ROBOT_URDF)
    p = Path(urdf)
    if not p.is_file():
        raise InputError(f"{p}: robot URDF does not exist")
    return p


@dataclass
class Limits:
    """Per-joint limits in the model's q order (all arrays ``(nv,)``).

    Attributes
    ----------
    names : list of str
    lower, upper : ndarray
        Joint range, rad ([M] Table 6.4-1).
    velocity : ndarray
        rad/s (an ESTIMATE for HOAP-3, from the motor board's velocity-limit command).
    torque_peak, torque_avg : ndarray
        Peak and average (RMS) ratings, N m ([M] Table 6.5-1).
    """

    names: list[str]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    torque_peak: np.ndarray
    torque_avg: np.ndarray

    def scaled(self, torque_scale: float = 1.0, velocity_scale: float = 1.0) -> "Limits":
        """A copy with the torque and velocity ratings multiplied (tests tighten them)."""
        return Limits(list(self.names), self.lower.copy(), self.upper.copy(),
                      self.velocity * velocity_scale, self.torque_peak * torque_scale,
                      self.torque_avg * torque_scale)


def _joint_names(model: pin.Model) -> list[str]:
    return [str(model.names[j]) for j in range(1, model.njoints)]


def _rated_limits(model: pin.Model, path: Path) -> Limits:
    """Ranges, velocity and peak effort from Pinocchio, the average torque rating from the
    URDF's ``<rating average=...>`` element (the peak where absent)."""
    names = _joint_names(model)
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise InputError(f"{path}: cannot parse URDF ({exc})") from None
    avg = {}
    for j in root.iter("joint"):
        r = j.find("rating")
        if r is not None and r.get("average") is not None:
            avg[j.get("name")] = float(r.get("average"))
    peak = np.asarray(model.effortLimit, dtype=float).copy()
    lim = Limits(
        names=names,
        lower=np.asarray(model.lowerPositionLimit, dtype=float).copy(),
        upper=np.asarray(model.upperPositionLimit, dtype=float).copy(),
        velocity=np.asarray(model.velocityLimit, dtype=float).copy(),
        torque_peak=peak,
        torque_avg=np.array([avg.get(n, peak[i]) for i, n in enumerate(names)]),
    )
    if np.any(lim.upper <= lim.lower) or np.any(lim.torque_peak <= 0) or np.any(lim.velocity <= 0):
        raise InputError(f"{path}: every joint needs a range, an effort and a velocity limit")
    return lim


class Robot:
    """One robot's workspace: the Pinocchio model, its data, its rated limits, its RNEA pool.

    Build it once (:func:`load_robot`) and pass it to every function that computes with the
    robot; the model must not be changed afterwards (the pool holds a copy of it, and the
    limits were read from it).

    Parameters
    ----------
    model : pinocchio.Model
        Fixed-base model, 1-DOF joints (nq = nv).
    urdf : path-like
        The file ``model`` was built from (its ``<rating average=...>`` elements give the
        average torque ratings).

    Attributes
    ----------
    model : pinocchio.Model
    data : pinocchio.Data
        Scratch space of the kinematics (IK, retargeting, stick figures).
    pool : pinocchio.ModelPool
        Model copies and data of ``rneaInParallel`` (grown to the threads asked for).
    limits : Limits
        The rated limits (ranges, velocity, peak and average torque), unscaled.
    urdf : Path
    """

    def __init__(self, model: pin.Model, urdf: str | Path):
        self.model = model
        self.urdf = Path(urdf)
        self.limits = _rated_limits(model, self.urdf)
        self.data = model.createData()
        self.pool = pin.ModelPool(model, 1)

    @property
    def nq(self) -> int:
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    @property
    def name(self) -> str:
        """The model's name: the URDF's path (stored in the artefacts as ``robot``)."""
        return str(self.model.name)

    def __repr__(self) -> str:
        return f"Robot({self.urdf}, nv={self.nv})"


def load_robot(urdf: str | Path | None = None, armature: float = 0.0) -> Robot:
    """Load the HOAP-3 upper body (or another URDF) as a fixed-base robot workspace.

    Parameters
    ----------
    urdf : path-like, optional
        URDF file; default the packaged ``configs/robots/hoap3_upper.urdf``.
    armature : float
        Rotor inertia reflected to each joint, kg m² (unpublished for HOAP-3: default 0; the
        ``[trajectory] armature`` setting, checked by :class:`TrajectorySettings`).

    Returns
    -------
    Robot
        nq = nv = 10 for the default model: head yaw, head pitch, then the left and right arm
        (shoulder pitch, roll, yaw, elbow), in Pinocchio's joint order (see ``model.names``).
    """
    path = urdf_path(urdf)
    if not math.isfinite(armature) or armature < 0:
        raise ConfigError(f"robot armature must be a number >= 0, got {armature}")
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        raise InputError(f"{path}: not a loadable URDF ({exc})") from None
    model.armature = np.full(model.nv, float(armature))
    model.name = str(path)
    return Robot(model, path)


def joint_names(robot: Robot) -> list[str]:
    """Names of the 1-DOF joints in q order."""
    return _joint_names(robot.model)


def joint_limits(robot: Robot) -> Limits:
    """A copy of the robot's rated limits (scale it with :meth:`Limits.scaled`)."""
    return robot.limits.scaled()


def arm_joint_indices(robot: Robot, side: str) -> np.ndarray:
    """q indices of one arm's shoulder pitch, roll, yaw and elbow, shape ``(4,)``."""
    model = robot.model
    pre = side[0]
    out = []
    for j in ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"):
        name = f"{pre}_{j}"
        if not model.existJointName(name):
            raise InputError(f"{model.name}: robot model has no joint {name!r}")
        out.append(model.joints[model.getJointId(name)].idx_q)
    return np.asarray(out, dtype=int)


def head_joint_indices(robot: Robot) -> np.ndarray:
    """q indices of head yaw and pitch, shape ``(2,)`` (empty when the model has no head)."""
    model = robot.model
    return np.asarray([model.joints[model.getJointId(n)].idx_q for n in ("head_yaw", "head_pitch")
                       if model.existJointName(n)], dtype=int)


def inverse_dynamics(robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                     threads: int = 1) -> np.ndarray:
    """Joint torques by the Recursive Newton-Euler Algorithm, gravity included (Equ. 23-30).

    Equ. 30, tau = ID(model, q, qd, qdd), is Pinocchio's ``rnea``; the samples are handed to
    ``rneaInParallel`` as one column-major batch so no Python runs per sample.

    Parameters
    ----------
    robot : Robot
        Its pool is grown to ``threads`` if smaller.
    q, v, a : ndarray, shape (n, nv)
    threads : int
        Worker threads for ``rneaInParallel`` (1: the same arithmetic as a ``pin.rnea`` loop).

    Returns
    -------
    ndarray, shape (n, nv)
        N m.
    """
    q = np.asarray(q, dtype=float)
    n = q.shape[0]
    if n == 0:
        return np.zeros((0, robot.nv))
    pool = robot.pool
    if threads > pool.size():
        pool.resize(threads)
    tau = np.empty((robot.nv, n), order="F")
    pin.rneaInParallel(int(threads), pool, np.asfortranarray(q.T),
                       np.asfortranarray(np.asarray(v, float).T),
                       np.asfortranarray(np.asarray(a, float).T), tau)
    return tau.T
