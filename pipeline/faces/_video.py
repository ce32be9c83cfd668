"""A synthetic video of one person whose emotion level follows a schedule, with its truth."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from scipy.interpolate import PchipInterpolator

from ..artefacts import write_artefact
from ..errors import ConfigError, InputError
from ._generate import DEFAULTS, face_box, level_label, render_one, sample_scene
from ._render import draw_background, make_identity

__all__ = ["VIDEO_DEFAULTS", "parse_schedule", "level_schedule", "render_video", "TRUTH_SCHEMA"]

TRUTH_SCHEMA = "emoreact.video_truth"

#: neutral -> very sad -> neutral -> very happy -> neutral, with holds (time s : level)
DEFAULT_SCHEDULE = "0:3, 1:3, 2.5:1, 3.5:1, 5:3, 6:3, 7.5:5, 8.5:5, 10:3, 11:3"

VIDEO_DEFAULTS: dict[str, Any] = {
    "video_width": 320,
    "video_height": 240,
    "video_fps": 25.0,
    "video_schedule": DEFAULT_SCHEDULE,
    "video_motion_deg": 4.0,
    "video_iod_fraction": 0.17,
    "video_color": True,
}


def parse_schedule(text: str | list) -> np.ndarray:
    """Parse ``"t0:level0, t1:level1, ..."`` (seconds, levels 1..5) into an (m, 2) array.

    Times must start at 0 and increase strictly; at least two keyframes.
    """
    if isinstance(text, (list, tuple, np.ndarray)):
        pairs = np.asarray(text, dtype=float)
    else:
        try:
            pairs = np.array([[float(v) for v in item.split(":")] for item in str(text).split(",")
                              if item.strip()])
        except ValueError:
            raise ConfigError(f"schedule {text!r}: expected 'time:level, time:level, ...'") from None
    if pairs.ndim != 2 or pairs.shape[1] != 2 or len(pairs) < 2:
        raise ConfigError(f"schedule {text!r}: need at least two 'time:level' keyframes")
    t, lv = pairs[:, 0], pairs[:, 1]
    if not np.isfinite(pairs).all() or t[0] != 0 or (np.diff(t) <= 0).any():
        raise ConfigError(f"schedule {text!r}: times must start at 0 and increase")
    if lv.min() < 1 or lv.max() > 5:
        raise ConfigError(f"schedule {text!r}: levels must lie in [1, 5]")
    return pairs


def level_schedule(schedule: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame times and levels: shape-preserving (PCHIP) interpolation through the keyframes,
    so levels never overshoot a keyframe (holds stay flat, ramps are smooth)."""
    n = int(np.floor(schedule[-1, 0] * fps + 1e-9)) + 1
    t = np.arange(n) / fps
    lv = PchipInterpolator(schedule[:, 0], schedule[:, 1])(t)
    return t, np.clip(lv, 1.0, 5.0)


def render_video(path: str | os.PathLike, cfg: dict | None, rng: np.random.Generator,
                 schedule: str | np.ndarray | None = None, *, truth_path: str | os.PathLike | None = None,
                 seed: int | None = None, progress=None, inputs=()) -> dict[str, Any]:
    """Render an mp4 of one synthetic person following a level schedule, and its truth artefact.

    Parameters
    ----------
    path : path-like
        Destination ``.mp4`` (codec 'mp4v'); written atomically and checked to decode.
    cfg : dict
        The ``[prepare]`` section (``video_*`` keys, plus the scene keys of the data set).
    rng : numpy.random.Generator
        Person, scene, head motion and noise.
    schedule : str or (m, 2) array, optional
        Keyframes ``time s : level``; default ``cfg["video_schedule"]`` (neutral -> very sad ->
        neutral -> very happy -> neutral).
    truth_path : path-like, optional
        Default: ``path`` with suffix ``.h5`` (schema ``emoreact.video_truth``: ``time`` (T,) s,
        ``level`` (T,), ``label`` (T,), ``landmarks`` (T, 68, 2) px, ``pose`` (T, 3) deg,
        ``box`` (T, 4) px).
    seed : int, optional
        Recorded in the truth artefact.
    progress : callable, optional
    inputs : iterable of path-like, optional
        Files the video was made from (e.g. the shipped shape modes), recorded with their
        SHA-256 in the truth artefact's ``inputs``.

    Returns
    -------
    dict
        ``level`` (T,), ``landmarks`` (T, 68, 2), ``pose`` (T, 3), ``time`` (T,), ``fps``,
        ``n_frames``, ``video`` (Path), ``truth`` (Path), ``subject_seed``.
    """
    c = dict(DEFAULTS)
    c.update(VIDEO_DEFAULTS)
    c.update({k: v for k, v in (cfg or {}).items() if k in c})
    fps = float(c["video_fps"])
    w, h = int(c["video_width"]), int(c["video_height"])
    if not (1.0 <= fps <= 120.0) or w < 64 or h < 64 or w % 2 or h % 2:
        raise ConfigError(f"prepare video: need fps 1..120 and even sizes >= 64, got {fps}, {w}x{h}")
    sched = parse_schedule(c["video_schedule"] if schedule is None else schedule)
    times, levels = level_schedule(sched, fps)
    color = bool(c["video_color"])
    subject_seed = int(rng.integers(0, 2**31 - 1))
    ident = make_identity(subject_seed, glasses_fraction=float(c["glasses_fraction"]))
    base = sample_scene(rng, c, (h, w), iod=float(c["video_iod_fraction"]) * min(h, w))
    base.sunglasses = False
    base.pose = np.zeros(3)
    bg = draw_background(h, w, rng, int(c["clutter"]), color)
    amp = float(c["video_motion_deg"])
    freq = np.array([0.13, 0.21, 0.09]) * rng.uniform(0.8, 1.2, 3)
    phase = rng.uniform(0, 2 * np.pi, 3)
    drift = rng.uniform(0, 2 * np.pi, 2)
    n = len(times)
    lms = np.empty((n, 68, 2), np.float32)
    poses = np.empty((n, 3), np.float32)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.stem + ".partial" + (out.suffix or ".mp4"))
    writer = cv2.VideoWriter(str(partial), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h), True)
    if not writer.isOpened():
        raise InputError(f"{out}: cannot open an mp4 writer (codec mp4v)")
    centre0 = base.centre.copy()
    frames = range(n) if progress is None else progress(range(n), total=n, desc="video",
                                                        unit="frame")
    try:
        for i in frames:
            t = times[i]
            base.pose = amp * np.sin(2 * np.pi * freq * t + phase) * np.array([1.0, 0.6, 0.5])
            base.centre = centre0 + 0.015 * min(h, w) * np.sin(2 * np.pi * 0.07 * t + drift)
            img, lm = render_one(ident, None, float(levels[i]), base, (h, w), bg, rng, color)
            writer.write(img if img.ndim == 3 else cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
            lms[i], poses[i] = lm, base.pose
        writer.release()
        decoded = _count_frames(partial)
        if decoded != n:
            raise InputError(f"{out}: wrote {n} frames but only {decoded} decode back")
        os.replace(partial, out)
    finally:
        writer.release()
        partial.unlink(missing_ok=True)
    truth = Path(truth_path) if truth_path is not None else out.with_suffix(".h5")
    arrays = {"time": times.astype(np.float32), "level": levels.astype(np.float32),
              "label": level_label(levels), "landmarks": lms, "pose": poses, "box": face_box(lms)}
    write_artefact(truth, TRUTH_SCHEMA, arrays,
                   attrs={"fps": fps, "n_frames": n, "width": w, "height": h,
                          "video": out.name, "subject_seed": subject_seed,
                          "schedule": sched.tolist(), "markup": "ibug68"},
                   units={"time": "s", "level": "level 1..5", "landmarks": "px", "pose": "deg",
                          "box": "px"},
                   config={"prepare": dict(cfg or {})}, seed=seed, inputs=inputs)
    return {"level": levels, "landmarks": lms, "pose": poses, "time": times, "fps": fps,
            "n_frames": n, "video": out, "truth": truth, "subject_seed": subject_seed}


def _count_frames(path: Path) -> int:
    cap = cv2.VideoCapture(str(path))
    try:
        k = 0
        while cap.isOpened():
            ok, _ = cap.read()
            if not ok:
                break
            k += 1
        return k
    finally:
        cap.release()
