"""Landmark error measures."""

from __future__ import annotations

import numpy as np

__all__ = ["nme", "normaliser"]

# outer eye corners of the iBUG 68-point markup (0-based)
OUTER_EYE_CORNERS = (36, 45)


def normaliser(truth: np.ndarray) -> np.ndarray:
    """Outer-eye-corner distance for 68-point shapes (the 300-W convention), otherwise the
    bounding-box diagonal; ``truth`` is ``(P, 2)`` or ``(n, P, 2)``."""
    t = np.asarray(truth, dtype=np.float64)
    if t.shape[-2] == 68:
        a, b = OUTER_EYE_CORNERS
        return np.linalg.norm(t[..., a, :] - t[..., b, :], axis=-1)
    ext = t.max(axis=-2) - t.min(axis=-2)
    return np.hypot(ext[..., 0], ext[..., 1])


def nme(pred: np.ndarray, truth: np.ndarray) -> np.ndarray | float:
    """Mean point-to-point error normalised by :func:`normaliser` of the truth."""
    p = np.asarray(pred, dtype=np.float64)
    t = np.asarray(truth, dtype=np.float64)
    e = np.linalg.norm(p - t, axis=-1).mean(axis=-1) / np.maximum(normaliser(t), 1e-9)
    return float(e) if np.ndim(e) == 0 else e
