"""A reaction (``reaction.h5`` or a :class:`emoreact.pipeline.react.Reaction`) and a gesture of
the trajectory library as ROS 2 bags.

Topics of :func:`reaction_bag` (all on the video's clock: log time and ``header.stamp`` are the
frame's time, 0 at the first frame):

* ``/hoap3/joint_trajectory`` — ``trajectory_msgs/msg/JointTrajectory``, one message: the HOAP-3
  plan, a point per frame;
* ``/xinren/joint_trajectory`` — ``trajectory_msgs/msg/JointTrajectory``, one message: the 7
  XIN-REN servos, a point per frame;
* ``/emotion/level`` — ``std_msgs/msg/Float32``, one per frame: the smoothed level 1..5 (NaN: no
  level yet);
* ``/emotion/raw_level`` — ``std_msgs/msg/Float32``, one per frame: the network's level (NaN: no
  face);
* ``/emotion/expression`` — ``hri_msgs/msg/Expression``, one per frame that has a smoothed level.

The HOAP-3 plan is **one** JointTrajectory for the whole video, not one per gesture: the per-frame
plan already holds the rest posture between gestures and the no-face holds inside them (the
gesture clock stops, wall time goes on), which a set of per-gesture messages could only express
by re-sending. Its points are ``reaction.h5``'s ``hoap3/q``, ``qd``, ``qdd`` at the frame times,
``time_from_start = time - time[0]``, ``header.stamp = 0`` (ros2_controllers: start on receipt),
joint names ``hoap3/joint_names`` (the library's, i.e. the URDF's joints in the model's order),
``effort`` empty (the RNEA torques are a verification, and a position controller refuses effort).
When the video ends mid-gesture the last frame still moves, and a controller refuses a trajectory
whose last point moves (ros2_controllers #567): that one point's velocities and accelerations are
written as zero — the robot stops on the last frame's pose — and the bag's custom data says so
(``emoreact.hoap3_stopped_at_end: "true"``). Every other number is ``reaction.h5``'s.

The XIN-REN trajectory's positions are the servo commands as they are (0..255, the seed's servo
units, not radians), velocities and accelerations empty (the plan is a command per frame); its
joints are named from :data:`emoreact.pipeline.xinren.SERVO_NAMES` (``ch1_eyebrow_up_down`` ...).

The expression (``hri_msgs``, ROS4HRI) reads the smoothed level ``L`` as the seed's single
sad-happy axis: ``expression`` is ``"sad"`` below the neutral band, ``"neutral"`` inside it (bounds
included, as the gesture law), ``"happy"`` above; ``valence = (L - 3) / 2`` in [-1, 1]; ``arousal``
NaN (not estimated); ``confidence`` 1 on a trusted face frame (its reading entered the smoother),
0 where the level is carried over (no face, or a reading outside the training range). A reaction
made with an expression classifier (``reaction.h5`` ``expression/probabilities``) names instead,
on each classified face frame, the classifier's top class (FER-2013's names as ROS4HRI's
constants, :data:`ROS4HRI_EXPRESSIONS`: ``fearful`` is ``"scared"``; seed 003's ``negative`` /
``positive`` have none and are written as they are) with its probability as ``confidence``;
``valence`` is still the level's.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..emotion._network import LEVEL_MAX, LEVEL_MIN
from ..errors import ArtefactError, InputError
from ._bag import BagMessage, RosBag
from ._messages import (EXPRESSION_TYPE, FLOAT32_TYPE, JOINT_TRAJECTORY_TYPE, expression, float32,
                        joint_trajectory, seconds_to_ns)
from ._validate import FLT_EPSILON, check_joint_trajectory

__all__ = [
    "HOAP3_FRAME", "ROS4HRI_EXPRESSIONS", "ReactionRecord", "TOPICS", "reaction_bag", "reaction_messages",
    "servo_joint_names", "trajectory_bag", "trajectory_messages",
]

#: The topics :func:`reaction_bag` writes and their message types.
TOPICS = {
    "/hoap3/joint_trajectory": JOINT_TRAJECTORY_TYPE,
    "/xinren/joint_trajectory": JOINT_TRAJECTORY_TYPE,
    "/emotion/level": FLOAT32_TYPE,
    "/emotion/raw_level": FLOAT32_TYPE,
    "/emotion/expression": EXPRESSION_TYPE,
}
#: ``header.frame_id`` of the HOAP-3 trajectories: the URDF's root link.
HOAP3_FRAME = "torso"
XINREN_FRAME = "xinren_head"
#: the classifier's class names as hri_msgs/Expression constants (ROS4HRI's ``SCARED`` for fear)
ROS4HRI_EXPRESSIONS = {"angry": "angry", "disgusted": "disgusted", "fearful": "scared",
                       "happy": "happy", "sad": "sad", "surprised": "surprised",
                       "neutral": "neutral"}


def servo_joint_names() -> list[str]:
    """The 7 XIN-REN servos as ROS joint names, from :data:`~emoreact.pipeline.xinren.SERVO_NAMES`
    (``"CH1 eyebrow up/down"`` → ``"ch1_eyebrow_up_down"``)."""
    from ..xinren import SERVO_NAMES

    return [re.sub(r"[^a-z0-9]+", "_", n.lower()).strip("_") for n in SERVO_NAMES]


@dataclass(frozen=True)
class ReactionRecord:
    """What a reaction bag is made of, as ``reaction.h5`` stores it (n frames, J HOAP-3 joints).

    Attributes
    ----------
    time : ndarray, shape (n,) float64
        Frame times, s.
    joint_names : list of str (J,)
    q, qd, qdd : ndarray, shape (n, J) float64
        HOAP-3 plan, rad, rad/s, rad/s².
    servos : ndarray, shape (n, 7) float32
        XIN-REN commands 0..255.
    smoothed, raw : ndarray, shape (n,) float32
        Smoothed and network level (NaN: none).
    trusted : ndarray, shape (n,) bool
    band : (float, float)
        The neutral band used.
    video : str
        The video's file name.
    fps : float
    expression : ndarray, shape (n, C) float32, or None
        The classifier's probabilities per frame (NaN rows: no face); None without one.
    expression_classes : tuple of str (C,)
    """

    time: np.ndarray
    joint_names: list[str]
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    servos: np.ndarray
    smoothed: np.ndarray
    raw: np.ndarray
    trusted: np.ndarray
    band: tuple[float, float]
    video: str
    fps: float
    expression: np.ndarray | None = None
    expression_classes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.expression is not None and self.expression.shape != (
                self.time.shape[0], len(self.expression_classes)):
            raise InputError(f"{self.video}: expression probabilities of shape "
                             f"{self.expression.shape} for {self.time.shape[0]} frames and "
                             f"{len(self.expression_classes)} classes")

    _H5_NAMES = ("time", "hoap3/joint_names", "hoap3/q", "hoap3/qd", "hoap3/qdd",
                 "xinren/servos", "smoothed_level", "raw_level", "trusted")

    @classmethod
    def from_h5(cls, path: str | Path) -> "ReactionRecord":
        """Read ``reaction.h5`` (checks the registry's schema and version).

        Raises
        ------
        ArtefactError
            Missing file (says how to make it), wrong schema, a dataset missing.
        """
        from ..artefacts import read_artefact
        from ..registry import ARTEFACTS

        art = read_artefact(path, ARTEFACTS["reaction"], names=cls._H5_NAMES)
        a = dict(art.arrays)
        classes = tuple(str(c) for c in art.attrs.get("expression_classes") or ())
        if classes:  # made with a classifier
            a["expression/probabilities"] = read_artefact(
                path, ARTEFACTS["reaction"], names=["expression/probabilities"]
            )["expression/probabilities"]
        try:
            return cls._make(a, band=art.attrs["neutral_band"],
                             video=Path(str(art.attrs["video"])).name, fps=art.attrs["fps"],
                             classes=classes)
        except (InputError, KeyError, TypeError, ValueError) as exc:
            # a damaged reaction.h5 is named as the culprit, not the video it was made from
            raise ArtefactError(f"{path}: {exc}") from None

    @classmethod
    def from_reaction(cls, reaction: Any) -> "ReactionRecord":
        """The arrays ``Reaction.write`` would store (same dtypes), without writing them."""
        from ..react import reaction_arrays

        ex = getattr(reaction, "expression", None)
        a, _, _ = reaction_arrays(reaction.perception, reaction.smoothed, reaction.schedule,
                                  reaction.hoap, reaction.xinren, expression=ex)
        return cls._make(a, band=reaction.band, video=reaction.info.path.name,
                         fps=reaction.info.fps, classes=() if ex is None else ex.class_names)

    @classmethod
    def _make(cls, a: dict, *, band, video: str, fps, classes=()) -> "ReactionRecord":
        t = np.asarray(a["time"], dtype=np.float64)
        if t.ndim != 1 or t.size == 0:
            raise InputError(f"{video}: a reaction with no frames has no bag")
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise InputError(f"{video}: frame times are not strictly increasing")
        lo, hi = (float(b) for b in band)
        # what the bag publishes must be a level or "no reading" (NaN, a frame without a face),
        # and a joint or servo command a number: anything else is a damaged file, refused here
        # rather than sent to a robot
        for key in ("smoothed_level", "raw_level"):
            v = np.asarray(a[key], dtype=np.float64)
            bad = ~np.isnan(v) & ~((v >= LEVEL_MIN) & (v <= LEVEL_MAX))
            if bad.any():
                raise InputError(f"{video}: {key} has {int(bad.sum())} values outside "
                                 f"[{LEVEL_MIN:g}, {LEVEL_MAX:g}] "
                                 f"(first at frame {int(np.flatnonzero(bad)[0])})")
        for key in ("hoap3/q", "hoap3/qd", "hoap3/qdd", "xinren/servos"):
            if not np.all(np.isfinite(np.asarray(a[key], dtype=np.float64))):
                raise InputError(f"{video}: {key} has non-finite values")
        probs = a.get("expression/probabilities")
        return cls(time=t, expression=None if probs is None else np.asarray(probs, np.float32),
                   expression_classes=tuple(str(c) for c in classes),
                   joint_names=[str(n) for n in a["hoap3/joint_names"]],
                   q=np.asarray(a["hoap3/q"], np.float64), qd=np.asarray(a["hoap3/qd"], np.float64),
                   qdd=np.asarray(a["hoap3/qdd"], np.float64),
                   servos=np.asarray(a["xinren/servos"], np.float32),
                   smoothed=np.asarray(a["smoothed_level"], np.float32),
                   raw=np.asarray(a["raw_level"], np.float32),
                   trusted=np.asarray(a["trusted"], bool), band=(lo, hi), video=str(video),
                   fps=float(fps))

    @property
    def n_frames(self) -> int:
        return int(self.time.shape[0])


def _expression_of(level: float, band: tuple[float, float]) -> str:
    if level < band[0]:
        return "sad"
    return "happy" if level > band[1] else "neutral"


def reaction_messages(reaction: Any) -> RosBag:
    """The messages of a reaction's bag (topics and rules in the module doc).

    Parameters
    ----------
    reaction : Reaction, ReactionRecord or path-like
        A :class:`emoreact.pipeline.react.Reaction`, or its ``reaction.h5``.

    Returns
    -------
    RosBag
        Both JointTrajectory messages already passed :func:`check_joint_trajectory`.

    Raises
    ------
    ArtefactError
        An unreadable ``reaction.h5``.
    InputError
        Frame times not strictly increasing, or a plan a controller would refuse.
    """
    if isinstance(reaction, ReactionRecord):
        rec = reaction
    elif isinstance(reaction, (str, Path)):
        rec = ReactionRecord.from_h5(reaction)
    else:
        rec = ReactionRecord.from_reaction(reaction)
    ns = seconds_to_ns(rec.time)
    from_start = ns - ns[0]
    qd, qdd = rec.qd.copy(), rec.qdd.copy()
    stopped = bool(np.max(np.abs(qd[-1])) > FLT_EPSILON)
    if stopped:  # the video ended mid-gesture: the robot stops on the last frame's pose
        qd[-1] = 0.0
        qdd[-1] = 0.0
    hoap = joint_trajectory(rec.joint_names, from_start, rec.q, velocities=qd,
                            accelerations=qdd, frame_id=HOAP3_FRAME)
    check_joint_trajectory(hoap, joints=rec.joint_names)
    names = servo_joint_names()
    xin = joint_trajectory(names, from_start, rec.servos, frame_id=XINREN_FRAME)
    check_joint_trajectory(xin, joints=names)
    msgs = [BagMessage("/hoap3/joint_trajectory", JOINT_TRAJECTORY_TYPE, int(ns[0]), hoap),
            BagMessage("/xinren/joint_trajectory", JOINT_TRAJECTORY_TYPE, int(ns[0]), xin)]
    for i in range(rec.n_frames):
        t = int(ns[i])
        level = float(rec.smoothed[i])
        msgs.append(BagMessage("/emotion/level", FLOAT32_TYPE, t, float32(level)))
        msgs.append(BagMessage("/emotion/raw_level", FLOAT32_TYPE, t, float32(rec.raw[i])))
        if math.isfinite(level):
            name, confidence = _expression_of(level, rec.band), 1.0 if rec.trusted[i] else 0.0
            if rec.expression is not None and np.isfinite(rec.expression[i]).all():
                k = int(np.argmax(rec.expression[i]))  # the classifier's reading of this face
                c = rec.expression_classes[k]
                name, confidence = ROS4HRI_EXPRESSIONS.get(c, c), float(rec.expression[i, k])
            msgs.append(BagMessage(
                "/emotion/expression", EXPRESSION_TYPE, t,
                expression(t, name, (level - 3.0) / 2.0, confidence)))
    from .. import __version__

    custom = {"emoreact.version": __version__, "emoreact.video": rec.video,
              "emoreact.fps": repr(rec.fps),
              "emoreact.neutral_band": f"{rec.band[0]!r},{rec.band[1]!r}",
              "emoreact.hoap3_stopped_at_end": "true" if stopped else "false"}
    return RosBag(messages=msgs, custom_data=custom)


def reaction_bag(reaction: Any, path: str | Path) -> Path:
    """Write a reaction's ROS 2 bag (MCAP) to the folder ``path``.

    Parameters
    ----------
    reaction : Reaction or path-like
        A :class:`emoreact.pipeline.react.Reaction` (e.g. just after ``Reaction.write``), or its
        ``reaction.h5``; both give the same bag.
    path : path-like
        The bag folder, e.g. ``outputs/react/<stem>/reaction_bag``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ArtefactError, InputError
        As :func:`reaction_messages`; ConfigError: ``path`` is a file or a non-bag folder.
    """
    return reaction_messages(reaction).write(path)


def trajectory_messages(trajectory: Any, joint_names: list[str]) -> RosBag:
    """One gesture of the trajectory library as a bag: a single JointTrajectory on
    ``/hoap3/joint_trajectory`` at log time 0 (``t``, ``q``, ``qd``, ``qdd`` of the trajectory,
    effort empty, ``header.stamp`` 0, frame ``torso``).

    Parameters
    ----------
    trajectory : emoreact.pipeline.hoap3.Trajectory
        ``t`` (N,) s from 0, ``q``, ``qd``, ``qdd`` (N, J).
    joint_names : list of str (J,)

    Raises
    ------
    InputError
        A trajectory a controller would refuse.
    """
    tr = trajectory
    msg = joint_trajectory(joint_names, seconds_to_ns(tr.t), tr.q, velocities=tr.qd,
                           accelerations=tr.qdd, frame_id=HOAP3_FRAME)
    check_joint_trajectory(msg, joints=joint_names)
    from .. import __version__

    custom = {"emoreact.version": __version__, "emoreact.kind": str(tr.kind),
              "emoreact.level": repr(float(tr.level)),
              "emoreact.duration": repr(float(tr.duration))}
    return RosBag([BagMessage("/hoap3/joint_trajectory", JOINT_TRAJECTORY_TYPE, 0, msg)], custom)


def trajectory_bag(trajectory: Any, joint_names: list[str], path: str | Path) -> Path:
    """Write :func:`trajectory_messages` as the bag folder ``path``; returns ``path``."""
    return trajectory_messages(trajectory, joint_names).write(path)
