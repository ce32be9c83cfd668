"""HOAP-3 reactions: teacher demonstrations to verified arm and head trajectories (seed 000 §6).

Pipeline: synthetic teacher (or a user's tag CSV) → Kalman filter / RTS smoother on the tags →
teacher IK (Equ. 19) → retargeting with null-space joint-limit avoidance (Equ. 20-22) → via points
and clamped cubic splines (Equ. 16-18) → time scaling by emotion level (§6.C) → RNEA torque,
velocity and range verification (Equ. 23-30), with optional retiming.

Public API (the artefact layout is in :mod:`._build`)::

    settings = TrajectorySettings(level_step=0.5)          # the [trajectory] section, validated
    build = build_trajectory_library(settings=settings,
                                     rng=stream(0, "trajectory.demonstrations"))
    build.write("outputs/trajectories.h5", seed=0); build.plot("outputs/plots")
    lib = load_library("outputs/trajectories.h5")
    tr = lib.stored(4.2)                      # nearest grid level: t, q, qd, qdd, tau
    robot = library_robot(lib)                # Robot workspace: model, data, limits, RNEA pool
    tr = lib.at_level(4.23, robot=robot)      # exactly this level, rebuilt and re-verified
    kind, seconds = gesture_for_level(4.2, lib.settings)
    report = verify_trajectory(robot, lib.limits, tr)   # re-verify (e.g. after retiming)
    export_trajectory(lib, level=5.0, fmt="ros").write("L5.yaml")
"""

from __future__ import annotations

from ._build import (PLOT_FILES, LibraryBuild, build_trajectory_library, demonstrations,
                     library_inputs, library_is_current, robot_and_limits)
from ._gesture import (GesturePlan, Trajectory, gesture_for_level, level_grid,
                       plan_from_demonstration, rest_posture, rest_trajectory)
from ._ik import human_ik, limit_distance, link_lengths_from_tags, retarget_arm
from ._kalman import kalman_tags
from ._library import (EXPORT_FORMATS, TrajectoryExport, TrajectoryLibrary, build_trajectories,
                       export_csv, export_ros, export_trajectory, library_robot, load_library,
                       ros_message, trajectory_for_level)
from ._robot import (ROBOT_URDF, Limits, Robot, arm_joint_indices, head_joint_indices,
                     inverse_dynamics, joint_limits, joint_names, load_robot, urdf_path)
from ._settings import KALMAN_MODELS, TrajectorySettings
from ._teacher import (GESTURES, TAG_COLUMNS, Demonstration, HumanArm, read_tags_csv,
                       synthesize_demonstration, write_tags_csv)
from ._verify import VerificationReport, fastest_duration, verify_trajectory

__all__ = [
    "Demonstration", "EXPORT_FORMATS", "GESTURES", "GesturePlan", "HumanArm", "KALMAN_MODELS",
    "LibraryBuild", "Limits", "PLOT_FILES", "ROBOT_URDF", "Robot", "TAG_COLUMNS", "Trajectory",
    "TrajectoryExport", "TrajectoryLibrary", "TrajectorySettings", "VerificationReport",
    "arm_joint_indices", "build_trajectories", "build_trajectory_library", "demonstrations",
    "export_csv", "export_ros", "export_trajectory", "fastest_duration", "gesture_for_level",
    "head_joint_indices", "human_ik", "inverse_dynamics", "joint_limits", "joint_names",
    "kalman_tags", "level_grid", "library_inputs", "library_is_current", "library_robot",
    "limit_distance", "link_lengths_from_tags", "load_library", "load_robot",
    "plan_from_demonstration", "read_tags_csv", "rest_posture", "rest_trajectory",
    "retarget_arm", "robot_and_limits", "ros_message", "synthesize_demonstration",
    "trajectory_for_level", "urdf_path", "verify_trajectory", "write_tags_csv",
]
