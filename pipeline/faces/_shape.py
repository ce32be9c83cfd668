"""68-point iBUG/300-W shape geometry: Procrustes alignment, PCA identity modes, 3-D lift and pose.

Shapes live in a *face frame*: centred on the landmark centroid, eyes horizontal, scaled so that the
distance between the two eye centres (the inter-ocular distance, IOD) is 1, x to the image right
and y down. Identity modes, expression displacements and depths are all in IOD units.
"""

from __future__ import annotations

import functools
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import InputError
from .._similarity import align_similarity, apply_similarity, generalised_procrustes

__all__ = [
    "N_POINTS",
    "JAW", "BROW_R", "BROW_L", "NOSE_BRIDGE", "NOSE_BASE", "EYE_R", "EYE_L", "LIP_OUTER",
    "LIP_INNER", "MIRROR", "mirror_points",
    "procrustes_align",
    "align_to",
    "shape_modes_path",
    "build_shape_modes",
    "ShapeModel",
    "load_shape_model",
    "point_depth",
    "rotation_matrix",
]

N_POINTS = 68
# iBUG 68-point groups, 0-based. "_R" is the subject's right = image left.
JAW = np.arange(0, 17)
BROW_R = np.arange(17, 22)
BROW_L = np.arange(22, 27)
NOSE_BRIDGE = np.arange(27, 31)
NOSE_BASE = np.arange(31, 36)
EYE_R = np.arange(36, 42)    # 36 outer corner, 39 inner corner, 37-38 upper lid, 40-41 lower lid
EYE_L = np.arange(42, 48)    # 42 inner corner, 45 outer corner, 43-44 upper lid, 46-47 lower lid
LIP_OUTER = np.arange(48, 60)  # 48 corner (image left), 49-53 upper lip, 54 corner, 55-59 lower
LIP_INNER = np.arange(60, 68)  # 60 corner, 61-63 upper inner, 64 corner, 65-67 lower inner

#: Point index of each point's left-right mirror image.
MIRROR = np.array(
    list(range(16, -1, -1))                       # jaw
    + [26, 25, 24, 23, 22, 21, 20, 19, 18, 17]    # brows
    + [27, 28, 29, 30]                            # nose bridge
    + [35, 34, 33, 32, 31]                        # nose base
    + [45, 44, 43, 42, 47, 46, 39, 38, 37, 36, 41, 40]  # eyes
    + [54, 53, 52, 51, 50, 49, 48, 59, 58, 57, 56, 55]  # outer lip
    + [64, 63, 62, 61, 60, 67, 66, 65],           # inner lip
    dtype=np.intp,
)


def mirror_points(points: np.ndarray, width: int) -> np.ndarray:
    """iBUG 68 points as seen in the left-right mirror image of an image ``width`` px wide:
    ``x' = width - 1 - x``, point ``i`` being the mirror of the source's point ``MIRROR[i]``.

    Parameters
    ----------
    points : ndarray, shape (68, 2)
    width : int

    Returns
    -------
    ndarray, shape (68, 2) float64 (mirroring twice gives the points back)
    """
    p = np.array(points, dtype=np.float64)
    if p.shape != (len(MIRROR), 2):
        raise InputError(f"mirroring needs {len(MIRROR)}-point iBUG landmarks, got shape "
                         f"{p.shape}")
    p[:, 0] = (width - 1) - p[:, 0]
    return p[MIRROR]


def _eye_centres(shape: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return shape[..., EYE_R, :].mean(axis=-2), shape[..., EYE_L, :].mean(axis=-2)


def _to_face_frame(shape: np.ndarray) -> np.ndarray:
    """Similarity-normalise one (68, 2) shape: centroid 0, eyes horizontal, IOD 1."""
    er, el = _eye_centres(shape)
    d = el - er
    iod = float(np.hypot(*d))
    c, s = d / iod
    rot = np.array([[c, s], [-s, c]])
    return (shape - shape.mean(axis=0)) @ rot.T / iod


def align_to(shapes: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Similarity-align each shape to ``target`` by least squares (no reflection).

    Parameters
    ----------
    shapes : ndarray, shape (n, P, 2)
    target : ndarray, shape (P, 2)
        Centred.

    Returns
    -------
    ndarray, shape (n, P, 2)
    """
    shapes = np.asarray(shapes, dtype=float)
    A, t = align_similarity(shapes, np.broadcast_to(target, shapes.shape))
    return apply_similarity(A, t, shapes)


def procrustes_align(shapes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Generalised Procrustes analysis of 2-D shapes, expressed in the face frame of the mean.

    Parameters
    ----------
    shapes : ndarray, shape (n, P, 2)

    Returns
    -------
    aligned : ndarray, shape (n, P, 2)
        In the face frame of the mean (centroid 0, eyes horizontal, IOD 1).
    mean : ndarray, shape (P, 2)
    """
    aligned, mean = generalised_procrustes(np.asarray(shapes, dtype=float))
    # The Procrustes mean is defined up to a similarity: put it (and every shape with it) in the
    # face frame the shipped modes and the renderer use.
    A, t = align_similarity(mean, _to_face_frame(mean))
    return apply_similarity(A, t, aligned), apply_similarity(A, t, mean)


def build_shape_modes(shapes: np.ndarray, n_modes: int = 12, mirror: bool = True) -> dict:
    """PCA identity shape modes from real landmark sets.

    Parameters
    ----------
    shapes : ndarray, shape (n, 68, 2)
        Pixel landmarks of real faces.
    n_modes : int
    mirror : bool
        Also use every face's mirror image, so the model has no left-right bias.

    Returns
    -------
    dict
        ``mean`` (68, 2), ``modes`` (n_modes, 68, 2) orthonormal, ``variances`` (n_modes,) in
        IOD², ``total_variance`` (sum of all eigenvalues), ``n_faces``.
    """
    shapes = np.asarray(shapes, dtype=float)
    if mirror:
        flipped = shapes.copy()
        flipped[..., 0] *= -1
        shapes = np.concatenate([shapes, flipped[:, MIRROR]])
    aligned, mean = procrustes_align(shapes)
    x = (aligned - mean).reshape(len(aligned), -1)
    _, sv, vt = np.linalg.svd(x, full_matrices=False)
    var = sv ** 2 / (len(x) - 1)
    return {
        "mean": mean.astype(np.float64),
        "modes": vt[:n_modes].reshape(n_modes, N_POINTS, 2),
        "variances": var[:n_modes],
        "total_variance": float(var.sum()),
        "n_faces": int(len(shapes) // (2 if mirror else 1)),
    }


class ShapeModel:
    """Mean shape and identity modes shipped in ``datasets/face_shape_modes.npz``.

    Attributes
    ----------
    mean : ndarray, shape (68, 2)
        Face frame, IOD 1.
    modes : ndarray, shape (k, 68, 2)
        Orthonormal PCA modes of the Procrustes-aligned real shapes.
    variances : ndarray, shape (k,)
        Their eigenvalues (IOD²).
    depth : ndarray, shape (68,)
        Per-point depth towards the camera (IOD units), for the 3-D lift.
    """

    def __init__(self, mean: np.ndarray, modes: np.ndarray, variances: np.ndarray):
        self.mean = np.asarray(mean, dtype=float)
        self.modes = np.asarray(modes, dtype=float)
        self.variances = np.asarray(variances, dtype=float)
        self.depth = point_depth(self.mean)

    @property
    def n_modes(self) -> int:
        return int(self.modes.shape[0])

    def shape(self, b: np.ndarray) -> np.ndarray:
        """The point distribution model of seed 000, Equ. 1: ``x = x_mean + P_s b_s``.

        Parameters
        ----------
        b : ndarray, shape (k,)
            Shape parameters ``b_s`` (IOD units; ``k <= n_modes``).

        Returns
        -------
        ndarray, shape (68, 2)
        """
        b = np.asarray(b, dtype=float)
        return self.mean + np.tensordot(b, self.modes[: b.shape[-1]], axes=(-1, 0))

    def project(self, aligned: np.ndarray) -> np.ndarray:
        """Mode coefficients of aligned shapes (n, 68, 2) -> (n, k)."""
        d = (np.asarray(aligned) - self.mean).reshape(len(aligned), -1)
        return d @ self.modes.reshape(self.n_modes, -1).T


def shape_modes_path() -> Path:
    """The shipped ``datasets/face_shape_modes.npz``: an input of every synthetic artefact, so
    rebuilding the modes makes those artefacts stale."""
    return Path(str(resources.files("emoreact.datasets").joinpath("face_shape_modes.npz")))


@functools.lru_cache(maxsize=4)
def load_shape_model(path: str | None = None) -> ShapeModel:
    """The shipped identity shape model (or one from ``path``)."""
    if path is None:
        path = str(shape_modes_path())
    try:
        with np.load(path) as z:
            return ShapeModel(z["mean"], z["modes"], z["variances"])
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"{path}: cannot read face shape modes ({exc})") from None


def point_depth(mean: np.ndarray) -> np.ndarray:
    """A generic per-point face depth (towards the camera, IOD units) for the 3-D lift.

    The face is treated as a vertical half-cylinder-like surface (depth falls off with the square
    of the horizontal distance from the midline, so the jaw's ends lie furthest back), plus the
    nose protruding and the eyes set in sockets. Only relative depth matters: it sets how points
    shift under yaw and pitch.
    """
    x = mean[:, 0] / max(np.abs(mean[JAW, 0]).max(), 1e-9)
    z = 0.55 * (1.0 - x ** 2)
    z[NOSE_BRIDGE] += np.array([0.05, 0.15, 0.27, 0.40])
    z[NOSE_BASE] += np.array([0.12, 0.20, 0.28, 0.20, 0.12])
    z[EYE_R] -= 0.08
    z[EYE_L] -= 0.08
    z[JAW[6:11]] -= 0.05  # chin sits behind the lips
    return z


def rotation_matrix(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """3x3 rotation for yaw (about the vertical axis, + turns the face to the image right),
    pitch (about the horizontal axis, + nods the face down) and roll (in-plane, + clockwise on
    screen), all in degrees, applied as roll @ pitch @ yaw. Axes: x right, y down, z to camera."""
    a, b, c = np.radians([yaw, pitch, roll])
    ry = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    rx = np.array([[1, 0, 0], [0, np.cos(b), np.sin(b)], [0, -np.sin(b), np.cos(b)]])
    rz = np.array([[np.cos(c), -np.sin(c), 0], [np.sin(c), np.cos(c), 0], [0, 0, 1]])
    return rz @ rx @ ry
