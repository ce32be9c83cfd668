"""When the HOAP-3 reacts, with which gesture, and how fast: seed 000's continuous adaptation.

Seed 000 §4 ("the trajectories can be modified to go faster or slower"): the sad and the happy
gesture are splines parameterised by time, and their total time follows the emotion level —
8 s for *very sad* changing linearly to 4 s towards neutral for the sad gesture, 4 s for *very
happy* changing linearly to 8 s towards neutral for the happy one. (The seed's sentence for the sad
side reads "rises linearly to 4s, then the trajectory is faster": the time *falls* from 8 s to
4 s; we read "rises" as the speed rising.) The seed does not say when a gesture starts; its robot
reacts "dynamically to the facial gestures" at 25 frames/s, so here:

* a gesture starts on the first frame whose smoothed level leaves the neutral band; its kind and
  duration are decided from the smoothed level *at that frame* (by the law passed in, normally
  :func:`emoreact.pipeline.hoap3.gesture_for_level`, which owns the band and the 4–8 s law);
* a gesture, once started, plays to its end (a trajectory verified for torque is not cut off
  mid-way); the next one is decided at that end from the level then — the same gesture again,
  the other gesture, or rest if the level is back in the neutral band;
* on frames without a face the robot holds its pose: the gesture clock stops and resumes with the
  face, so a gesture is never played blind, and no gesture starts without a face;
* on an *untrusted* face frame (its network input is out of the training range, ``[react]
  max_novelty``) a gesture in progress plays on — the face is there — but none starts: the level
  the robot would act on is not a reading it can trust.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError, InputError

__all__ = ["Gesture", "ReactionSchedule", "schedule_reactions"]

#: ``level -> (kind or None, duration s)``; None means the level is in the neutral band.
GestureLaw = Callable[[float], "tuple[str | None, float]"]


@dataclass(frozen=True)
class Gesture:
    """One scheduled gesture.

    Attributes
    ----------
    kind : str
        ``"sad"`` or ``"happy"`` (whatever the law returns).
    level : float
        Smoothed level at its start frame, the one its duration was decided from.
    duration : float
        Trajectory time, s (gesture clock; wall time is longer by any no-face holds).
    start : int
        First frame (gesture clock 0).
    stop : int
        One past its last frame (the frame where the next decision is taken), or ``n_frames``
        when the video ends first.
    completed : bool
        False when the video ended before the gesture did.
    """

    kind: str
    level: float
    duration: float
    start: int
    stop: int
    completed: bool


@dataclass
class ReactionSchedule:
    """The per-frame HOAP-3 plan: which gesture plays and where on its clock.

    Attributes
    ----------
    gesture : ndarray, shape (n_frames,), int32
        Index into :attr:`gestures`; -1 while the robot rests.
    clock : ndarray, shape (n_frames,), float64
        Gesture time in s at each frame, 0..duration; NaN while resting.
    hold : ndarray, shape (n_frames,), bool
        Frames where the robot holds its pose because no face was seen.
    gestures : list of Gesture
    fps : float
    """

    gesture: np.ndarray
    clock: np.ndarray
    hold: np.ndarray
    gestures: list[Gesture] = field(default_factory=list)
    fps: float = 25.0

    @property
    def n_frames(self) -> int:
        return int(self.gesture.shape[0])


def schedule_reactions(level: np.ndarray, face_found: np.ndarray, fps: float,
                       law: GestureLaw, trusted: np.ndarray | None = None,
                       onset_frames: int = 1, onset_evidence: float = 0.0,
                       band: tuple[float, float] | None = None) -> ReactionSchedule:
    """Plan the gestures frame by frame from the smoothed level.

    Parameters
    ----------
    level : ndarray, shape (n_frames,)
        Smoothed level 1..5 (NaN where nothing is known yet).
    face_found : ndarray, shape (n_frames,), bool
        False on frames without a face: the robot holds.
    fps : float
        Frame rate; the gesture clock advances 1/fps per frame with a face.
    law : callable
        ``law(level) -> (kind, duration_s)``, kind None inside the neutral band.
    trusted : ndarray, shape (n_frames,), bool, optional
        Face frames whose level reading is trusted; a gesture is decided only on these (default:
        every face frame).
    onset_frames : int
        A gesture starts only after this many consecutive trusted frames call for the same kind
        (1: at the first such frame). A short debounce keeps one stray reading, e.g. the first
        trusted frame after a run of untrusted ones, from committing the robot to a 4–8 s gesture.
    onset_evidence : float
        ... and only once the level's excess beyond ``band`` summed over that run (``band[0] -
        level`` for a sad call, ``level - band[1]`` for a happy one, times ``1 / fps``) reaches
        this many level-seconds (0: the run's length alone decides). Evidence accumulated to a
        bound, as in sequential decisions (Wald's sequential test; the drift-diffusion model of
        Ratcliff 1978): a deep excursion starts the gesture after ``onset_frames``, a shallow one
        only once it has lasted long enough to be as sure — on a talker the level swings a few
        tenths past the band for a second at a time (cap12: 3.5 gestures a seed at 0 over 6
        training seeds, 1.0 at 0.25), while an expression a level beyond it is answered as soon.
    band : (float, float), optional
        The neutral band the law holds in; needed when ``onset_evidence`` > 0.

    Returns
    -------
    ReactionSchedule
    """
    lv = np.asarray(level, dtype=np.float64)
    ff = np.asarray(face_found, dtype=bool)
    if lv.ndim != 1 or ff.shape != lv.shape:
        raise InputError(f"level {lv.shape} and face_found {ff.shape} must be (n_frames,) alike")
    tr = ff if trusted is None else np.asarray(trusted, dtype=bool)
    if tr.shape != lv.shape:
        raise InputError(f"trusted {tr.shape} must be (n_frames,) like level {lv.shape}")
    if not (np.isfinite(fps) and fps > 0):
        raise ConfigError(f"frame rate must be > 0, got {fps}")
    if int(onset_frames) < 1:
        raise ConfigError(f"onset_frames must be at least 1, got {onset_frames}")
    onset = int(onset_frames)
    need = float(onset_evidence)
    if not (np.isfinite(need) and need >= 0):
        raise ConfigError(f"onset_evidence must be >= 0 level-seconds, got {onset_evidence}")
    if need > 0 and (band is None or len(band) != 2):
        raise ConfigError("onset_evidence needs the neutral band (band=(low, high))")
    low, high = (float(band[0]), float(band[1])) if need > 0 else (0.0, 0.0)
    evidence = 0.0
    streak_kind: str | None = None
    streak = 0
    n = lv.shape[0]
    dt = 1.0 / fps
    gesture = np.full(n, -1, dtype=np.int32)
    clock = np.full(n, np.nan)
    hold = np.zeros(n, dtype=bool)
    gestures: list[Gesture] = []
    active: dict | None = None

    def decide(t: int) -> dict | None:
        kind, duration = law(float(lv[t]))
        if kind is None:
            return None
        if not (np.isfinite(duration) and duration > 0):
            raise ConfigError(f"gesture law gave duration {duration} s for level {lv[t]:.3f}")
        return {"kind": str(kind), "level": float(lv[t]), "duration": float(duration),
                "start": t, "clock": 0.0}

    def close(t: int, completed: bool) -> None:
        assert active is not None
        gestures.append(Gesture(active["kind"], active["level"], active["duration"],
                                active["start"], t, completed))

    for t in range(n):
        seen = bool(ff[t]) and np.isfinite(lv[t])
        if active is not None:
            if seen:
                active["clock"] += dt
                if active["clock"] >= active["duration"] - 1e-9:
                    close(t, True)  # the gesture ended: decide the next from the level now
                    active = None
            else:
                hold[t] = True
        if active is None and seen:
            if tr[t]:
                kind = law(float(lv[t]))[0]
                same = kind is not None and kind == streak_kind
                streak = streak + 1 if same else int(kind is not None)
                excess = 0.0 if kind is None else max(
                    0.0, (low - float(lv[t])) if kind == "sad" else (float(lv[t]) - high))
                evidence = (evidence if same else 0.0) + excess * dt
                streak_kind = kind
                if streak >= onset and evidence >= need - 1e-12:
                    active = decide(t)
                    streak, streak_kind, evidence = 0, None, 0.0
            else:
                streak, streak_kind, evidence = 0, None, 0.0
        elif active is None and not seen:
            hold[t] = True
            streak, streak_kind, evidence = 0, None, 0.0
        if active is not None:
            gesture[t] = len(gestures)
            clock[t] = active["clock"]
    if active is not None:
        close(n, False)
    return ReactionSchedule(gesture, clock, hold, gestures, float(fps))
