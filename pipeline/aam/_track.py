"""Tracking an AAM through a video: each frame starts from the previous frame's fit, and the
face is re-detected when the fit quality (texture residual) drops or the track is lost.

A fit from the previous frame's runs only the model's finest ``track_levels`` levels (default 1).
The coarse level's regressors learnt the corrections a start from a Haar box needs, and from a
start that is already right they move it: on a person the model has not met the track then
drifts (cap12 with the real faces' fold model that never saw its talker, coarse to fine from
the last fit: NME 0.094 against dlib, 36 % of frames below 0.08; the finest level alone, as
react's :class:`~emoreact.pipeline.react.GuardedTracker` does: 0.029, 99.9 %)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import ConfigError
from ._detect import init_shape_from_box
from ._fit import FitResult, fit_aam

__all__ = ["AAMTracker"]


class AAMTracker:
    """Frame-to-frame AAM fitting.

    Parameters
    ----------
    model : AAM
    cfg : mapping, optional
        The keyword options below as a mapping (its values win; another key is a
        :class:`ConfigError`).
    redetect_residual : float, optional
        Re-detect when the last fit's residual exceeds it (None or <= 0: the model's
        ``residual_threshold``).
    redetect_every : int
        Re-detect periodically anyway, every this many frames (0 = never).
    track_levels : int
        A fit from the last frame's runs only the finest this many levels (0 = all; see the
        module docstring).

    Attributes
    ----------
    last : FitResult or None
    detections : int
        How many times the detector ran.
    """

    def __init__(self, model, cfg: Mapping[str, Any] | None = None, *,
                 redetect_residual: float | None = None, redetect_every: int = 0,
                 track_levels: int = 1):
        options = {"redetect_residual": redetect_residual, "redetect_every": redetect_every,
                   "track_levels": track_levels}
        unknown = sorted(set(cfg or {}) - set(options))
        if unknown:
            raise ConfigError(f"AAMTracker: unknown option(s) {unknown} (known: {sorted(options)})")
        options.update(cfg or {})
        self.model = model
        thr = options["redetect_residual"]
        self.redetect_residual = float(model.residual_threshold if thr is None or thr <= 0 else thr)
        self.redetect_every = int(options["redetect_every"] or 0)
        self.track_levels = int(options["track_levels"] or 0)
        self.last: FitResult | None = None
        self.frames = 0
        self.detections = 0

    def reset(self) -> None:
        self.last = None

    def _detect(self, gray: np.ndarray) -> FitResult | None:
        self.detections += 1
        boxes = self.model.detector(gray)
        if len(boxes) == 0:
            return None
        return fit_aam(self.model, gray, init_shape_from_box(self.model, boxes[0]))

    def update(self, gray: np.ndarray) -> FitResult | None:
        """Fit one frame; None when no face is found (the track is then lost)."""
        self.frames += 1
        periodic = self.redetect_every > 0 and self.frames % self.redetect_every == 0
        if self.last is None or periodic:
            res = self._detect(gray)
        else:
            # from the last frame's fit: no mirrored second fit (AAM.mirror_fit) and no retry
            # from shifted starts (AAM.retry_shifts), as in react: a failed one re-detects
            res = fit_aam(self.model, gray, self.last.landmarks, mirror=False, retry=(),
                          levels=self.track_levels)
            if res.residual > self.redetect_residual:
                fresh = self._detect(gray)
                if fresh is not None and fresh.residual < res.residual:
                    res = fresh
        # a fit that still fails the quality test is returned (flagged) but not tracked from:
        # the next frame starts from a fresh detection instead of drifting with it
        self.last = res if res is not None and res.residual <= self.redetect_residual else None
        return res
