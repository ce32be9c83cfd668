"""From a demonstration to a time-scalable robot gesture: Kalman → IK → retarget → via points →
clamped cubic spline (Equ. 16-18), and the seed's duration law (§6.C)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline

from ..errors import ConfigError, InputError
from ._ik import human_ik, link_lengths_from_tags, retarget_arm
from ._kalman import kalman_tags
from ._robot import Limits, Robot, arm_joint_indices, head_joint_indices
from ._settings import TrajectorySettings
from ._teacher import SIDES, Demonstration, HumanArm

__all__ = [
    "GesturePlan",
    "Trajectory",
    "gesture_for_level",
    "level_grid",
    "plan_from_demonstration",
    "rest_posture",
    "rest_trajectory",
]

KINDS = ("sad", "happy")


@dataclass
class Trajectory:
    """A sampled joint trajectory of the robot.

    Attributes
    ----------
    kind : str
        "happy", "sad" or "rest".
    level : float
    duration : float
        s.
    t : ndarray, shape (n,)
    q, qd, qdd : ndarray, shape (n, nv)
        rad, rad/s, rad/s².
    tau : ndarray or None, shape (n, nv)
        N m, filled by verification.
    """

    kind: str
    level: float
    duration: float
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray | None = None
    report: object | None = None
    nominal_duration: float | None = None


@dataclass
class GesturePlan:
    """Via points of one gesture over normalised time s in [0, 1] (Equ. 16).

    Attributes
    ----------
    kind : str
    s : ndarray, shape (k,)
    q : ndarray, shape (k, nv)
        Robot joint via points, rad; the first and last are the rest posture.
    """

    kind: str
    s: np.ndarray
    q: np.ndarray
    meta: dict = field(default_factory=dict)

    def spline(self) -> CubicSpline:
        """Clamped cubic spline through the via points (Equ. 17-18): C2, zero end velocities."""
        return CubicSpline(self.s, self.q, bc_type="clamped", axis=0)

    def sample(self, duration: float, rate: float, level: float = float("nan")) -> Trajectory:
        """The gesture played in ``duration`` seconds, sampled at ``rate`` Hz (both ends included).

        Time scaling q(t) = S(t/T): velocities scale by 1/T and accelerations by 1/T².
        """
        if not (duration > 0 and math.isfinite(duration)) or not rate > 0:
            raise ConfigError(f"gesture duration and rate must be > 0 (got {duration}, {rate})")
        n = int(round(duration * rate)) + 1
        t = np.linspace(0.0, duration, n)
        S = self.spline()
        s = t / duration
        return Trajectory(kind=self.kind, level=level, duration=float(duration), t=t, q=S(s),
                          qd=S(s, 1) / duration, qdd=S(s, 2) / duration**2)


def rest_posture(robot: Robot, settings: TrajectorySettings) -> np.ndarray:
    """The rest posture (nv,): arms hanging with bent elbows, head straight (``rest_arm_deg``,
    ``rest_head_deg``; the right arm mirrors roll and yaw)."""
    q = np.zeros(robot.nq)
    arm = np.radians(np.asarray(settings.rest_arm_deg, dtype=float))
    q[arm_joint_indices(robot, "left")] = arm
    q[arm_joint_indices(robot, "right")] = arm * np.array([1, -1, -1, 1])
    h = head_joint_indices(robot)
    if h.size:
        q[h] = np.radians(np.asarray(settings.rest_head_deg, dtype=float))[: h.size]
    return q


def rest_trajectory(robot: Robot, settings: TrajectorySettings, level: float) -> Trajectory:
    """Holding the rest posture for ``rest_hold_s`` (the neutral band's "reaction")."""
    hold = float(settings.rest_hold_s)
    rate = float(settings.rate_hz)
    n = int(round(hold * rate)) + 1
    q = np.repeat(rest_posture(robot, settings)[None], n, axis=0)
    z = np.zeros_like(q)
    return Trajectory(kind="rest", level=level, duration=hold, t=np.linspace(0, hold, n), q=q,
                      qd=z, qdd=z.copy())


def level_grid(settings: TrajectorySettings) -> np.ndarray:
    """Levels level_min, level_min + level_step, ..., level_max (rounded to 1e-6), shape (L,)."""
    lo, hi = float(settings.level_min), float(settings.level_max)
    step = float(settings.level_step)
    n = int(math.floor((hi - lo) / step + 1e-9)) + 1
    return np.round(lo + step * np.arange(n), 6)


def gesture_for_level(level: float, settings: TrajectorySettings) -> tuple[str | None, float]:
    """The seed's reaction law (§6.C): which gesture, and how long it takes.

    Sad below the neutral band, its duration falling linearly from ``sad_duration[0]`` (8 s) at
    level 1 to ``sad_duration[1]`` (4 s) at level 3 ("very sad" is the slowest); happy above the
    band, from ``happy_duration[0]`` (8 s) at level 3 to ``happy_duration[1]`` (4 s) at level 5
    ("very happy" is the fastest). Inside ``neutral_band`` the robot holds its rest posture.

    Parameters
    ----------
    level : float
        Emotion level in [1, 5].
    settings : TrajectorySettings
        ``neutral_band``, ``sad_duration``, ``happy_duration``, ``rest_hold_s``.

    Returns
    -------
    kind : "sad", "happy" or None
    duration : float
        s (for None: the rest hold ``rest_hold_s``).
    """
    level = float(level)
    if not math.isfinite(level) or not 1.0 - 1e-9 <= level <= 5.0 + 1e-9:
        raise InputError(f"emotion level must be a number in [1, 5], got {level}")
    lo, hi = (float(x) for x in settings.neutral_band)
    if lo <= level <= hi:
        return None, float(settings.rest_hold_s)
    if level < lo:
        d1, d3 = (float(x) for x in settings.sad_duration)
        return "sad", float(np.interp(level, [1.0, 3.0], [d1, d3]))
    d3, d5 = (float(x) for x in settings.happy_duration)
    return "happy", float(np.interp(level, [3.0, 5.0], [d3, d5]))


def plan_from_demonstration(demo: Demonstration, robot: Robot, limits: Limits,
                            settings: TrajectorySettings) -> tuple[GesturePlan, dict]:
    """Turn a teacher's recording into robot via points.

    Steps (seed §6.A): Kalman filter/RTS smoother on the tags; teacher IK (Equ. 19); hand path
    scaled by the robot/teacher arm-length ratio and followed by each robot arm with null-space
    joint-limit avoidance (Equ. 20-22); ``via_points`` via points equally spaced in time, blended
    into the rest posture over ``end_blend`` at both ends so every gesture starts and ends at rest.

    Parameters
    ----------
    demo : Demonstration
    robot : Robot
        Its ``data`` is the kinematics' scratch space.
    limits : Limits
        The (scaled) limits the via points must keep inside.
    settings : TrajectorySettings
        ``kalman_*``, ``ik_gain``, ``ik_substeps``, ``null_space_gain``, ``via_points``,
        ``end_blend``, ``via_inner_margin_deg`` and the rest posture.

    Returns
    -------
    plan : GesturePlan
    intermediate : dict of ndarray
        ``filtered`` (T, 2, 3, 3), ``filtered_vel``, ``q_human`` (T, 8), ``q_robot`` (T, nv)
        sampled at the demonstration's frames.
    """
    pos, vel = kalman_tags(demo.t, demo.tags, model=settings.kalman_model,
                           process_noise=float(settings.kalman_process_noise),
                           measurement_noise=float(settings.kalman_measurement_noise),
                           smoother=bool(settings.kalman_smoother))
    up, fo = link_lengths_from_tags(pos)
    human = HumanArm(up, fo)
    gain, sub = float(settings.ik_gain), int(settings.ik_substeps)
    q_h = human_ik(human, demo.t, pos, vel, gain=gain, substeps=sub)
    model, data = robot.model, robot.data
    ratio_arm = {}
    rest = rest_posture(robot, settings)
    q_r = np.repeat(rest[None], len(demo.t), axis=0)
    for a, side in enumerate(SIDES):
        idx = arm_joint_indices(robot, side)
        pin.framesForwardKinematics(model, data, np.zeros(model.nq))
        pre = side[0]
        hand, sh = model.getFrameId(f"{pre}_hand"), model.getFrameId(f"{pre}_shoulder_pitch_link")
        robot_len = float(np.linalg.norm(data.oMf[hand].translation - data.oMf[sh].translation))
        ratio = robot_len / (up + fo)
        ratio_arm[side] = ratio
        x = ratio * (pos[:, a, 2] - pos[:, a, 0])
        xd = ratio * (vel[:, a, 2] - vel[:, a, 0])
        q_r[:, idx] = retarget_arm(robot, limits, side, demo.t, x, xd, rest[idx], gain=gain,
                                   null_gain=float(settings.null_space_gain), substeps=sub)
    h = head_joint_indices(robot)
    if h.size:
        q_r[:, h] = demo.head[:, : h.size]
    k = int(settings.via_points)
    s_all = (demo.t - demo.t[0]) / (demo.t[-1] - demo.t[0])
    s_via = np.linspace(0.0, 1.0, k)
    q_via = np.stack([np.interp(s_via, s_all, q_r[:, j]) for j in range(model.nv)], axis=1)
    # The teacher starts and ends at rest, so the IK's ends differ from the robot's rest posture
    # only by noise and the null-space swivel: blend to rest over ``end_blend`` of the gesture.
    blend = float(settings.end_blend)
    u = np.clip(np.minimum(s_via, 1.0 - s_via) / blend, 0.0, 1.0)
    w = 0.5 * (1.0 + np.cos(np.pi * u))  # 1 at the ends, 0 beyond the blend
    q_via = w[:, None] * rest[None] + (1.0 - w[:, None]) * q_via
    # Keep via points a little inside the ranges so spline overshoot rarely reaches the 1° margin.
    inner = math.radians(float(settings.via_inner_margin_deg))
    clipped = int(np.sum((q_via < limits.lower + inner) | (q_via > limits.upper - inner)))
    q_via = np.clip(q_via, limits.lower + inner, limits.upper - inner)
    plan = GesturePlan(kind=demo.kind, s=s_via, q=q_via,
                       meta={"upper_arm_m": up, "forearm_m": fo, "clipped_via": clipped,
                             **{f"ratio_{s}": r for s, r in ratio_arm.items()}})
    return plan, {"filtered": pos, "filtered_vel": vel, "q_human": q_h, "q_robot": q_r}
