"""XIN-REN's 48 feature points, their facial regions, and retargeting from the iBUG 68-point markup.

Point numbering follows the seed's Table IV (1-based in the paper, 0-based here):

=========  =====================  ==========================================
region     paper numbers          here (0-based)
=========  =====================  ==========================================
eyeball    1-2                    0-1   (left, right pupil)
nose tip   3 (alignment ref.)     2
mouth      4-5, 39-44             3-4 (corners), 38-40 upper lip, 41-43 lower
jaw        6-12                   5-11  (left to right along the chin)
eyebrow    13-22                  12-16 left brow, 17-21 right brow
eyes       23-38                  22-29 left eye, 30-37 right eye (8 each)
cheek      45-48                  44-47
=========  =====================  ==========================================

"Left" is the image left. The face region is ``w = 100`` by ``h = 150`` px (Sec. VII-A), x to the
right and y down.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = [
    "FACE_W",
    "FACE_H",
    "N_POINTS",
    "NOSE_TIP",
    "REGIONS",
    "neutral_shape",
    "region_of_point",
    "retarget_68_to_48",
    "CORRESPONDENCE_68",
]

FACE_W = 100.0
FACE_H = 150.0
N_POINTS = 48
NOSE_TIP = 2

# region -> 0-based point indices (Table IV)
REGIONS: dict[str, tuple[int, ...]] = {
    "Eyebrow": tuple(range(12, 22)),
    "Eyes": tuple(range(22, 38)),
    "Eyeball": (0, 1),
    "Mouth": (3, 4, 38, 39, 40, 41, 42, 43),
    "Cheek": (44, 45, 46, 47),
    "Jaw": tuple(range(5, 12)),
}


def region_of_point() -> np.ndarray:
    """(48,) str: the Table IV region of every point ("Nose" for the alignment reference)."""
    out = np.array(["Nose"] * N_POINTS, dtype=object)
    for name, idx in REGIONS.items():
        out[list(idx)] = name
    return out.astype(str)


def _eye(cx: float, cy: float, outer_sign: float) -> list[tuple[float, float]]:
    # outer corner, upper lid outer->inner, inner corner, lower lid inner->outer
    hw, hh = 9.0, 4.0
    o, i = cx + outer_sign * hw, cx - outer_sign * hw
    xs = [cx + outer_sign * 4.5, cx, cx - outer_sign * 4.5]
    up = [(x, cy - hh * (0.85 if k != 1 else 1.0)) for k, x in enumerate(xs)]
    lo = [(x, cy + hh * (0.85 if k != 1 else 1.0)) for k, x in enumerate(reversed(xs))]
    return [(o, cy), *up, (i, cy), *lo]


def neutral_shape() -> np.ndarray:
    """The simulator's rest geometry (before any servo moves), ``(48, 2)`` px in the 100x150 region."""
    pts: list[tuple[float, float]] = [(32.0, 58.0), (68.0, 58.0), (50.0, 88.0),
                                      (36.0, 112.0), (64.0, 112.0)]
    for phi in np.deg2rad([160, 135, 110, 90, 70, 45, 20]):  # jaw, left to right
        pts.append((50.0 + 40.0 * np.cos(phi), 80.0 + 62.0 * np.sin(phi)))
    brow_y = [44.0, 41.0, 40.0, 41.0, 43.0]
    pts += [(x, y) for x, y in zip([20.0, 26.0, 32.0, 38.0, 44.0], brow_y)]
    pts += [(x, y) for x, y in zip([56.0, 62.0, 68.0, 74.0, 80.0], brow_y[::-1])]
    pts += _eye(32.0, 58.0, -1.0) + _eye(68.0, 58.0, +1.0)
    pts += [(43.0, 109.0), (50.0, 108.0), (57.0, 109.0), (57.0, 116.0), (50.0, 118.0), (43.0, 116.0)]
    pts += [(22.0, 82.0), (33.0, 95.0), (67.0, 95.0), (78.0, 82.0)]
    out = np.asarray(pts, dtype=float)
    assert out.shape == (N_POINTS, 2)
    return out


# --------------------------------------------------------------------------- 68 -> 48 retargeting
# Each robot point is a convex combination of iBUG-68 landmarks (0-based indices): a list of
# (index, weight). Pupils are not in the 68 markup, so the eyeball points follow the eye centroid;
# cheeks are not marked either, so they are interpolated between the jaw line, the lower eyelid
# and the nose wing, which is where the zygomatic raise shows on the 2-D shape.
def _avg(*idx: int) -> list[tuple[int, float]]:
    return [(i, 1.0 / len(idx)) for i in idx]


CORRESPONDENCE_68: list[list[tuple[int, float]]] = [
    _avg(36, 37, 38, 39, 40, 41),          # 1 left eyeball  <- left eye centroid (image left)
    _avg(42, 43, 44, 45, 46, 47),          # 2 right eyeball
    [(30, 1.0)],                           # 3 nose tip
    [(48, 1.0)], [(54, 1.0)],              # 4-5 mouth corners
    [(3, 1.0)], [(5, 1.0)], [(7, 1.0)], [(8, 1.0)], [(9, 1.0)], [(11, 1.0)], [(13, 1.0)],  # jaw
    [(17, 1.0)], [(18, 1.0)], [(19, 1.0)], [(20, 1.0)], [(21, 1.0)],                      # brow L
    [(22, 1.0)], [(23, 1.0)], [(24, 1.0)], [(25, 1.0)], [(26, 1.0)],                      # brow R
    # left eye: outer corner, upper outer/mid/inner, inner corner, lower inner/mid/outer
    [(36, 1.0)], [(37, 1.0)], _avg(37, 38), [(38, 1.0)], [(39, 1.0)], [(40, 1.0)], _avg(40, 41),
    [(41, 1.0)],
    # right eye (outer corner is 45 in the markup)
    [(45, 1.0)], [(44, 1.0)], _avg(43, 44), [(43, 1.0)], [(42, 1.0)], [(47, 1.0)], _avg(46, 47),
    [(46, 1.0)],
    [(61, 1.0)], [(62, 1.0)], [(63, 1.0)], [(65, 1.0)], [(66, 1.0)], [(67, 1.0)],          # lips
    [(1, 0.45), (41, 0.35), (31, 0.20)],   # 45 left upper cheek
    [(4, 0.40), (31, 0.35), (48, 0.25)],   # 46 left lower cheek
    [(12, 0.40), (35, 0.35), (54, 0.25)],  # 47 right lower cheek
    [(15, 0.45), (46, 0.35), (35, 0.20)],  # 48 right upper cheek
]
assert len(CORRESPONDENCE_68) == N_POINTS


def _mapping_matrix() -> np.ndarray:
    m = np.zeros((N_POINTS, 68))
    for r, terms in enumerate(CORRESPONDENCE_68):
        for i, w in terms:
            m[r, i] += w
    return m


_MAP = _mapping_matrix()


def _check68(arr: np.ndarray, name: str) -> None:
    if arr.shape[-2:] != (68, 2):
        raise InputError(f"{name}: expected 68-point landmarks (..., 68, 2), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: landmarks contain NaN or inf")


def _interocular(p: np.ndarray) -> np.ndarray:
    return np.linalg.norm(p[..., 1, :] - p[..., 0, :], axis=-1)


def _eye_to_mouth(p: np.ndarray) -> np.ndarray:
    eyes = 0.5 * (p[..., 0, :] + p[..., 1, :])
    mouth = 0.5 * (p[..., 3, :] + p[..., 4, :])
    return np.linalg.norm(mouth - eyes, axis=-1)


def retarget_68_to_48(landmarks68: np.ndarray, neutral68: np.ndarray,
                      robot_neutral: np.ndarray | None = None) -> np.ndarray:
    """Retarget a performer's 68-point landmark sequence to target shapes of the robot's 48 points.

    Steps: (1) map 68 -> 48 points with the convex combinations in :data:`CORRESPONDENCE_68`;
    (2) remove the performer's rigid head motion by similarity-aligning every frame to the neutral
    frame on the nose tip (as Algorithm 2, line 4, does with the SVD method); (3) scale the
    neutral-relative displacement per axis by the face-size ratio, x by the inter-pupil distance and
    y by the eye-line-to-mouth distance of robot vs performer, and add it to the robot's neutral:
    ``S*(t) = S0 + diag(s_x, s_y) (h(t) - h0)``.

    Parameters
    ----------
    landmarks68 : ndarray, shape (T, 68, 2)
        Performer landmarks in px (x, y), one frame per row.
    neutral68 : ndarray, shape (68, 2)
        The performer's neutral face (the sequence's initial shape).
    robot_neutral : ndarray, shape (48, 2), optional
        The robot's ``S0``; default :func:`neutral_shape`.

    Returns
    -------
    ndarray, shape (T, 48, 2)
        Robot target shapes ``S*(t)`` in the robot's 100x150 px face region.
    """
    from ._align import align_to  # local import: _align imports this module's constants

    lm = np.asarray(landmarks68, dtype=float)
    nt = np.asarray(neutral68, dtype=float)
    if lm.ndim == 2:
        lm = lm[None]
    if lm.ndim != 3:
        raise InputError(f"landmarks68: expected shape (T, 68, 2), got {np.shape(landmarks68)}")
    _check68(lm, "landmarks68")
    _check68(nt, "neutral68")
    s0 = neutral_shape() if robot_neutral is None else np.asarray(robot_neutral, dtype=float)
    h = np.einsum("rk,tkd->trd", _MAP, lm)
    h0 = _MAP @ nt
    h = align_to(h, h0, NOSE_TIP)
    sx = _interocular(s0) / max(_interocular(h0), 1e-9)
    sy = _eye_to_mouth(s0) / max(_eye_to_mouth(h0), 1e-9)
    if not (np.isfinite(sx) and np.isfinite(sy)) or _interocular(h0) < 1e-6:
        raise InputError("neutral68: degenerate neutral face (coincident eyes)")
    return s0[None] + (h - h0[None]) * np.array([sx, sy])
