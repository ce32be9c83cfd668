"""Closed-loop inverse kinematics of the teacher and retargeting to HOAP-3 (Equ. 19-22)."""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ._robot import Limits, Robot, arm_joint_indices
from ._teacher import SIDES, HumanArm

__all__ = ["damped_pinv", "human_ik", "link_lengths_from_tags", "retarget_arm",
           "limit_distance"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _track(step, q, t, x_ref, xd_ref, substeps: int, settle: int, settle_step=None):
    """Integrate a closed-loop IK law (Equ. 19-20) along a reference, yielding q at every frame.

    ``step(q, x, xd, dt)`` advances q by one explicit Euler step. The first frame is first
    reached by ``settle`` steps at zero reference velocity (with ``settle_step`` if given); between
    frames the reference is interpolated linearly over ``substeps`` steps.
    """
    dt0 = float(np.median(np.diff(t)))
    first = step if settle_step is None else settle_step
    for _ in range(settle):
        q = first(q, x_ref[0], np.zeros_like(xd_ref[0]), dt0)
    for k in range(len(t)):
        if k > 0:
            dt = (t[k] - t[k - 1]) / substeps
            for j in range(1, substeps + 1):
                w = j / substeps
                q = step(q, (1 - w) * x_ref[k - 1] + w * x_ref[k],
                         (1 - w) * xd_ref[k - 1] + w * xd_ref[k], dt)
        yield q


def damped_pinv(J: np.ndarray, damping: float = 1e-3) -> np.ndarray:
    """Damped least-squares pseudo-inverse J^T (J J^T + λ² I)^-1 (the Moore-Penrose inverse as
    λ → 0; the small λ keeps the straight-elbow singularity bounded)."""
    m = J.shape[0]
    return J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(m), np.eye(m))


def link_lengths_from_tags(tags: np.ndarray) -> tuple[float, float]:
    """Median shoulder-elbow and elbow-hand distances over both arms and all frames, m.

    Parameters
    ----------
    tags : ndarray, shape (T, 2, 3, 3)
    """
    up = np.linalg.norm(tags[:, :, 1] - tags[:, :, 0], axis=-1)
    fo = np.linalg.norm(tags[:, :, 2] - tags[:, :, 1], axis=-1)
    return float(np.nanmedian(up)), float(np.nanmedian(fo))


def human_ik(arm: HumanArm, t: np.ndarray, pos: np.ndarray, vel: np.ndarray, *, gain: float = 10.0,
             substeps: int = 4, q0: np.ndarray | None = None) -> np.ndarray:
    """Teacher joint angles from filtered tags by closed-loop IK, Equ. 19.

    q̇_H = J_H† [ẋ_H + K (x_H − k(q_H))] with x_H the elbow and hand positions relative to the
    shoulder tag (6 rows per arm, so the 4 joints are fully determined: the seed's "only the
    position of the arm is considered"), integrated by explicit Euler at ``substeps`` steps per
    frame with the target interpolated linearly.

    Parameters
    ----------
    arm : HumanArm
    t : ndarray, shape (T,)
    pos, vel : ndarray, shape (T, 2, 3, 3)
        Filtered tag positions (m) and velocities (m/s).
    gain : float
        K, 1/s.
    substeps : int
    q0 : ndarray, shape (8,), optional
        Initial guess (default: arms hanging, elbows bent); refined at frame 0 before tracking.

    Returns
    -------
    ndarray, shape (T, 8)
        Left then right (pitch, roll, yaw, elbow), rad.
    """
    if gain <= 0 or substeps < 1:
        raise ConfigError("[trajectory] ik_gain must be > 0 and ik_substeps >= 1")
    rel = pos[:, :, 1:] - pos[:, :, :1]            # (T, 2, 2, 3) elbow, hand from the shoulder
    rel_v = vel[:, :, 1:] - vel[:, :, :1]
    model, data = arm.model, arm.data
    q = arm.q_full(np.radians([80, 10, 0, -30, 80, -10, 0, -30]) if q0 is None else q0)
    out = np.zeros((len(t), 8))
    fr = {s: arm.frames[s] for s in SIDES}

    def step(q, x_ref, xd_ref, dt):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        qd = np.zeros(model.nv)
        for a, s in enumerate(SIDES):
            sh, el, ha = fr[s]
            o = data.oMf[sh].translation
            x = np.concatenate([data.oMf[el].translation - o, data.oMf[ha].translation - o])
            J = np.vstack([pin.getFrameJacobian(model, data, el, _LWA)[:3],
                           pin.getFrameJacobian(model, data, ha, _LWA)[:3]])[:, arm.idx[s]]
            err = x_ref[a].reshape(-1) - x
            qd[arm.idx[s]] = damped_pinv(J) @ (xd_ref[a].reshape(-1) + gain * err)
        return q + dt * qd

    for k, q in enumerate(_track(step, q, t, rel, rel_v, substeps, settle=300)):
        out[k, :4] = q[arm.idx["left"]]
        out[k, 4:] = q[arm.idx["right"]]
    return out


def limit_distance(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Normalised distance to the nearer joint limit, 0 at a limit and 0.5 mid-range."""
    return np.minimum(q - lower, upper - q) / (upper - lower)


def retarget_arm(robot: Robot, limits: Limits, side: str, t: np.ndarray, x_ref: np.ndarray,
                 xd_ref: np.ndarray, q_init: np.ndarray, *, gain: float = 10.0,
                 null_gain: float = 20.0, substeps: int = 4, settle: int = 300,
                 min_flex: float = np.radians(20.0)) -> np.ndarray:
    """One robot arm following a hand path with joint-limit avoidance in the null space.

    Equ. 20: q̇_R = J† [ẋ + K (x − k(q_R))] + α(q_R), Equ. 21: α = (I − J† J) q̇_0, Equ. 22:
    q̇_0,i = −k_l (q_R,i − q̄_R,i) / (q_R,i,M − q_R,i,m)². The seed's Equ. 20 writes J_H and x_H;
    we read them as the robot's hand Jacobian and the teacher's hand path scaled to the robot
    (the arms share one joint structure), and Equ. 22's "q_H,i" as the robot joint q_R,i, which
    makes q̇_0 the negative gradient of the classic joint-range criterion Σ((q−q̄)/(q_M−q_m))²/2
    (the garbled subscript would not keep the robot away from its own limits).

    Parameters
    ----------
    robot : Robot
        The robot (its ``data`` is the IK's scratch space).
    limits : Limits
    side : {"left", "right"}
    t : ndarray, shape (T,)
    x_ref, xd_ref : ndarray, shape (T, 3)
        Hand position relative to the robot's shoulder (m) and its velocity (m/s).
    q_init : ndarray, shape (4,)
        Starting joint angles of this arm (refined on frame 0 by the task term alone).
    gain, null_gain : float
        K (1/s) and k_l (>= 0; 0 disables the null-space term).
    substeps, settle : int
    min_flex : float
        Smallest elbow flexion the reach clamp allows, rad.

    Returns
    -------
    ndarray, shape (T, 4)
    """
    if null_gain < 0:
        # a direct call's guard; from the config, TrajectorySettings checks null_space_gain
        raise ConfigError(f"null_gain (k_l of Equ. 22) must be >= 0, got {null_gain}")
    idx = arm_joint_indices(robot, side)
    model, data = robot.model, robot.data
    pre = side[0]
    hand = model.getFrameId(f"{pre}_hand")
    shoulder = model.getFrameId(f"{pre}_shoulder_pitch_link")
    lo, hi = limits.lower[idx], limits.upper[idx]
    mid, span2 = 0.5 * (lo + hi), (hi - lo) ** 2
    q = np.zeros(model.nq)
    q[idx] = q_init
    out = np.zeros((len(t), 4))

    def step(q, x, xd, dt, null_gain=null_gain):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, hand, _LWA)[:3, idx]
        p = data.oMf[hand].translation - data.oMf[shoulder].translation
        Jp = damped_pinv(J)
        qd0 = -null_gain * (q[idx] - mid) / span2
        qd = Jp @ (xd + gain * (x - p)) + (np.eye(4) - Jp @ J) @ qd0
        q = q.copy()
        q[idx] += dt * qd
        return q

    # The arm-length ratio can ask for more reach than the robot has with its elbow bent by
    # ``min_flex``: such targets are pulled in along the shoulder-hand line (never a straight,
    # singular elbow at its +1° limit).
    ua = float(np.linalg.norm(model.jointPlacements[model.getJointId(f"{pre}_elbow")].translation))
    fa = float(np.linalg.norm(model.frames[hand].placement.translation))
    reach = np.sqrt(ua**2 + fa**2 + 2 * ua * fa * np.cos(min_flex))
    dist = np.linalg.norm(x_ref, axis=1, keepdims=True)
    scale = np.minimum(1.0, reach / np.maximum(dist, 1e-9))
    x_ref, xd_ref = x_ref * scale, xd_ref * scale
    # settling uses the task term alone, so the first target is reached without a swivel drift
    settle_step = functools.partial(step, null_gain=0.0)
    for k, q in enumerate(_track(step, q, t, x_ref, xd_ref, substeps, settle, settle_step)):
        out[k] = q[idx]
    return out
