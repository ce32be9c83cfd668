"""Tracking an AAM through a video: each frame starts from the previous frame's fit, and the
face is re-detected when the fit quality (texture residual) drops or the track is lost."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._detect import detect_faces, init_shape_from_box
from ._fit import FitResult, fit_aam

__all__ = ["AAMTracker"]


class AAMTracker:
    """Frame-to-frame AAM fitting.

    Parameters
    ----------
    model : AAM
    cfg : dict, optional
        ``redetect_residual`` (float; default the model's ``residual_threshold``): re-detect when
        the last fit's residual exceeds it; ``redetect_every`` (int, 0 = never): re-detect
        periodically anyway.

    Attributes
    ----------
    last : FitResult or None
    detections : int
        How many times the detector ran.
    """

    def __init__(self, model, cfg: dict[str, Any] | None = None):
        cfg = dict(cfg or {})
        self.model = model
        thr = cfg.get("redetect_residual")
        self.redetect_residual = float(model.residual_threshold if thr is None or thr <= 0 else thr)
        self.redetect_every = int(cfg.get("redetect_every", 0) or 0)
        self.last: FitResult | None = None
        self.frames = 0
        self.detections = 0

    def reset(self) -> None:
        self.last = None

    def _detect(self, gray: np.ndarray) -> FitResult | None:
        self.detections += 1
        boxes = detect_faces(gray, **self.model.meta.get("detector", {}))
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
            res = fit_aam(self.model, gray, self.last.landmarks)
            if res.residual > self.redetect_residual:
                fresh = self._detect(gray)
                if fresh is not None and fresh.residual < res.residual:
                    res = fresh
        # a fit that still fails the quality test is returned (flagged) but not tracked from:
        # the next frame starts from a fresh detection instead of drifting with it
        self.last = res if res is not None and res.residual <= self.redetect_residual else None
        return res
