"""Geometric descriptors of the face "splines" (seed §6.B, Fig. 21b) for the emotion stage.

Every descriptor is computed in a face frame that removes position, scale and in-plane
rotation: the origin is the midpoint of the two eye centres, the x axis runs from the subject's
right eye to the left eye, y points down the face, and lengths are in units of the inter-ocular
(eye-centre) distance. Heights are reported positive *upwards* (towards the brows) so that, e.g.,
raised mouth corners (a smile) give a positive ``mouth_corner_height``.

Indices follow the iBUG 68-point markup (0-based): jaw 0-16, brows 17-21 (subject's right) and
22-26, nose 27-35, eyes 36-41 and 42-47, outer lips 48-59, inner lips 60-67.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["FEATURE_NAMES", "face_frame", "shape_features"]

FEATURE_NAMES = (
    "mouth_corner_height_right", "mouth_corner_height_left", "mouth_corner_height",
    "upper_lip_curvature", "lower_lip_curvature", "mouth_opening", "mouth_width",
    "inner_brow_height_right", "inner_brow_height_left", "inner_brow_height",
    "brow_slope_right", "brow_slope_left", "brow_slope",
    "eye_opening_right", "eye_opening_left", "eye_opening",
)


def face_frame(landmarks: np.ndarray) -> np.ndarray:
    """Landmarks ``(n, 68, 2)`` in the scale- and rotation-normalised face frame (see module)."""
    L = np.asarray(landmarks, dtype=np.float64)
    er = L[:, 36:42].mean(axis=1)
    el = L[:, 42:48].mean(axis=1)
    centre = (er + el) / 2
    axis = el - er
    iod = np.maximum(np.linalg.norm(axis, axis=1), 1e-9)
    ux = axis / iod[:, None]
    uy = np.stack([-ux[:, 1], ux[:, 0]], axis=1)           # x rotated +90°: down the face in images
    rel = L - centre[:, None]
    x = (rel * ux[:, None]).sum(-1) / iod[:, None]
    y = (rel * uy[:, None]).sum(-1) / iod[:, None]
    return np.stack([x, y], axis=-1)


def _curvature(pts: np.ndarray) -> np.ndarray:
    """Signed curvature ``y'' = 2a`` (upward-positive) of a lip contour: the least-squares
    parabola ``y = a x² + b x + c`` through its points, for each shape (``pts`` is ``(n, k, 2)``).

    The seed reads the lips as splines (§6.B); an interpolating spline through all of a lip's
    points follows the Cupid's bow of the upper lip and the jitter of fitted points, so its
    second derivative at the middle swings far beyond anything an expression does on real
    faces (on a real talking-head video it left the synthetic training range in 23 % of
    frames, and tracked the level with correlation 0.17 on the synthetic training faces). The
    least-squares parabola — a smoothing spline without interior knots — measures the lip's
    overall bend: correlation 0.71 (upper) and 0.80 (lower) with the level, no frame out of
    range on that video.
    """
    p = np.asarray(pts, dtype=np.float64)
    x, y = p[..., 0] - p[..., 0].mean(axis=1, keepdims=True), -p[..., 1]
    V = np.stack([x * x, x, np.ones_like(x)], axis=-1)                     # (n, k, 3)
    G = np.einsum("nki,nkj->nij", V, V)
    r = np.einsum("nki,nk->ni", V, y)
    ok = np.abs(np.linalg.det(G)) > 1e-12
    out = np.zeros(p.shape[0])
    if ok.any():
        out[ok] = 2.0 * np.linalg.solve(G[ok], r[ok][..., None])[:, 0, 0]
    return out


def shape_features(landmarks: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """The geometric descriptors of mouth, brows and eyes, normalised for scale and rotation.

    Parameters
    ----------
    landmarks : ndarray, shape (n, 68, 2) (or (68, 2))
        iBUG-68 landmarks in pixels.

    Returns
    -------
    features : ndarray, shape (n, F) float32
        F = 16 columns named by ``names``; NaN rows where the landmarks are NaN.
    names : list of str
    """
    L = np.asarray(landmarks, dtype=np.float64)
    if L.ndim == 2:
        L = L[None]
    if L.ndim != 3 or L.shape[1:] != (68, 2):
        raise InputError(f"shape_features needs iBUG 68-point landmarks (n, 68, 2), got {L.shape}")
    bad = ~np.isfinite(L).all(axis=(1, 2))
    L = np.where(bad[:, None, None], 0.0, L)                 # NaN rows: computed on zeros, masked below
    F = face_frame(L)
    up = -F[..., 1]                                            # height, positive upwards
    centre = (up[:, 51] + up[:, 57] + up[:, 62] + up[:, 66]) / 4
    mc_r = up[:, 48] - centre
    mc_l = up[:, 54] - centre
    upper = _curvature(F[:, [48, 49, 50, 51, 52, 53, 54]])
    lower = _curvature(F[:, [54, 55, 56, 57, 58, 59, 48]])
    opening = np.linalg.norm(F[:, [61, 62, 63]] - F[:, [67, 66, 65]], axis=-1).mean(axis=1)
    width = np.linalg.norm(F[:, 48] - F[:, 54], axis=-1)
    eye_r = F[:, 36:42].mean(axis=1)
    eye_l = F[:, 42:48].mean(axis=1)
    ib_r = up[:, 21] + eye_r[:, 1]
    ib_l = up[:, 22] + eye_l[:, 1]
    # brow slope: rise of the inner end over the outer end per unit width, both brows measured
    # towards the face's midline so that a frown (inner ends low) is negative on both sides
    sl_r = (up[:, 21] - up[:, 17]) / np.maximum(np.abs(F[:, 21, 0] - F[:, 17, 0]), 1e-6)
    sl_l = (up[:, 22] - up[:, 26]) / np.maximum(np.abs(F[:, 26, 0] - F[:, 22, 0]), 1e-6)

    def eye_open(a: int) -> np.ndarray:
        v = (np.linalg.norm(F[:, a + 1] - F[:, a + 5], axis=-1)
             + np.linalg.norm(F[:, a + 2] - F[:, a + 4], axis=-1)) / 2
        return v / np.maximum(np.linalg.norm(F[:, a] - F[:, a + 3], axis=-1), 1e-6)

    eo_r, eo_l = eye_open(36), eye_open(42)
    feats = np.column_stack([
        mc_r, mc_l, (mc_r + mc_l) / 2, upper, lower, opening, width,
        ib_r, ib_l, (ib_r + ib_l) / 2, sl_r, sl_l, (sl_r + sl_l) / 2,
        eo_r, eo_l, (eo_r + eo_l) / 2,
    ]).astype(np.float32)
    feats[bad] = np.nan
    return feats, list(FEATURE_NAMES)
