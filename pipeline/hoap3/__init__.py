"""HOAP-3 reactions: teacher demonstrations to verified arm and head trajectories (seed 000 §6).

Pipeline: synthetic teacher (or a user's tag CSV) → Kalman filter / RTS smoother on the tags →
teacher IK (Equ. 19) → retargeting with null-space joint-limit avoidance (Equ. 20-22) → via points
and clamped cubic splines (Equ. 16-18) → time scaling by emotion level (§6.C) → RNEA torque,
velocity and range verification (Equ. 23-30), with optional retiming.

Public API (CONTRACTS.md)::

    model = load_robot()                      # pinocchio.Model, 10 DOF
    limits = joint_limits(model)              # Limits (ranges, velocity, peak/average torque)
    kind, seconds = gesture_for_level(4.2, cfg)          # cfg = the [trajectory] section
    lib = load_library("outputs/trajectories.h5")
    tr = lib.stored(4.2)                      # nearest grid level: t, q, qd, qdd, tau
    tr = lib.at_level(4.23)                   # exactly this level, rebuilt and re-verified
    report = verify_trajectory(model, limits, tr)       # re-verify (e.g. after retiming)
"""

from __future__ import annotations

import numpy as np

from ._gesture import (GesturePlan, Trajectory, gesture_for_level, level_grid,
                       plan_from_demonstration, rest_posture, rest_trajectory)
from ._ik import human_ik, limit_distance, link_lengths_from_tags, retarget_arm
from ._kalman import kalman_tags
from ._library import (SCHEMA, TrajectoryLibrary, build_trajectories, export_csv, export_ros,
                       library_arrays, load_library, ros_message, trajectory_for_level)
from ._robot import (ROBOT_URDF, Limits, arm_joint_indices, head_joint_indices, inverse_dynamics,
                     joint_limits, joint_names, load_robot)
from ._teacher import (GESTURES, TAG_COLUMNS, Demonstration, HumanArm, read_tags_csv,
                       synthesize_demonstration, write_tags_csv)
from ._verify import VerificationReport, fastest_duration, verify_trajectory

__all__ = [
    "Demonstration", "GESTURES", "ROBOT_URDF", "GesturePlan", "HumanArm", "Limits", "SCHEMA", "TAG_COLUMNS",
    "Trajectory", "TrajectoryLibrary", "VerificationReport", "arm_joint_indices",
    "build_trajectories", "demonstrations", "export_csv", "export_ros", "fastest_duration",
    "gesture_for_level", "head_joint_indices", "human_ik", "inverse_dynamics", "joint_limits",
    "joint_names", "kalman_tags", "level_grid", "library_arrays", "limit_distance",
    "link_lengths_from_tags", "load_library", "load_robot", "plan_from_demonstration",
    "read_tags_csv", "rest_posture", "rest_trajectory", "retarget_arm", "robot_and_limits",
    "ros_message", "synthesize_demonstration", "trajectory_for_level", "verify_trajectory",
    "write_tags_csv",
]


def robot_and_limits(cfg: dict):
    """``(model, limits)`` from a ``[trajectory]`` section: URDF, armature, torque/velocity scale."""
    from ..errors import ConfigError

    ts, vs = float(cfg["torque_scale"]), float(cfg["velocity_scale"])
    if not (ts > 0 and vs > 0):
        raise ConfigError("[trajectory] torque_scale and velocity_scale must be > 0")
    model = load_robot(cfg.get("urdf") or None, float(cfg["armature"]))
    return model, joint_limits(model, cfg.get("urdf") or None).scaled(ts, vs)


def demonstrations(cfg: dict, rng: np.random.Generator) -> dict[str, Demonstration]:
    """The happy and sad demonstrations: the user's CSV where ``happy_csv``/``sad_csv`` is set,
    else the synthetic teacher (one sub-stream of ``rng`` per gesture, happy first)."""
    out = {}
    for kind in ("happy", "sad"):
        sub = np.random.default_rng(rng.integers(0, 2**63 - 1))
        csv_path = str(cfg.get(f"{kind}_csv") or "")
        if csv_path:
            out[kind] = read_tags_csv(csv_path, kind)
        else:
            out[kind] = synthesize_demonstration(
                kind, sub, duration=float(cfg["demo_duration_s"]), fps=float(cfg["demo_fps"]),
                noise=float(cfg["tag_noise_m"]), drop_prob=float(cfg["drop_prob"]),
                upper_arm=float(cfg["human_upper_arm_m"]), forearm=float(cfg["human_forearm_m"]))
    return out
