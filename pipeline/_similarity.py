"""Least-squares similarity transforms between 2-D point sets: the one implementation every stage
uses (AAM shape normalisation, the synthetic faces' Procrustes statistics, react's retargeting),
and generalised Procrustes analysis on them.

Shapes are ``(P, 2)`` arrays (x then y) or stacks ``(n, P, 2)``. A similarity is stored as a
``(2, 2)`` matrix ``A = [[a, -b], [b, a]]`` (scale times rotation, no reflection) and a translation
``t``: ``y = x @ A.T + t``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["align_similarity", "apply_similarity", "generalised_procrustes", "invert_similarity",
           "similarity_params"]


def align_similarity(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares similarity taking ``src`` onto ``dst``.

    Parameters
    ----------
    src, dst : ndarray, shape (P, 2) or (n, P, 2)

    Returns
    -------
    A : ndarray, shape (2, 2) or (n, 2, 2)
    t : ndarray, shape (2,) or (n, 2)
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    mu_s = src.mean(axis=-2, keepdims=True)
    mu_d = dst.mean(axis=-2, keepdims=True)
    s = src - mu_s
    d = dst - mu_d
    norm = np.maximum((s * s).sum(axis=(-1, -2)), 1e-12)
    a = (s * d).sum(axis=(-1, -2)) / norm
    b = (s[..., 0] * d[..., 1] - s[..., 1] * d[..., 0]).sum(axis=-1) / norm
    A = np.stack([np.stack([a, -b], -1), np.stack([b, a], -1)], -2)
    t = mu_d[..., 0, :] - np.einsum("...ij,...j->...i", A, mu_s[..., 0, :])
    return A, t


def apply_similarity(A: np.ndarray, t: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """``pts @ A.T + t`` for one or a stack of similarities (broadcasting over the stack)."""
    return np.einsum("...ij,...pj->...pi", A, pts) + t[..., None, :]


def invert_similarity(A: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The inverse similarity ``(A^-1, -A^-1 t)``."""
    Ai = np.linalg.inv(A)
    return Ai, -np.einsum("...ij,...j->...i", Ai, t)


def similarity_params(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scale and rotation angle (radians) of similarity matrices ``(..., 2, 2)``."""
    a = A[..., 0, 0]
    b = A[..., 1, 0]
    return np.hypot(a, b), np.arctan2(b, a)


def generalised_procrustes(shapes: np.ndarray, max_iter: int = 50,
                           tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Generalised Procrustes alignment of a set of shapes (Cootes' iterative mean alignment).

    Each shape is aligned by a similarity to the current mean; the mean is re-estimated, centred,
    scaled to unit Frobenius norm and re-aligned to the first estimate (so it cannot drift in
    rotation) until it stops changing.

    Parameters
    ----------
    shapes : ndarray, shape (n, P, 2)

    Returns
    -------
    aligned : ndarray, shape (n, P, 2)
        Every shape in the mean's frame (centred, about unit norm).
    mean : ndarray, shape (P, 2)
        Centred, unit-norm mean shape ``x̃`` of Equ. 1.
    """
    X = np.asarray(shapes, dtype=np.float64)
    X = X - X.mean(axis=1, keepdims=True)
    ref = X[0] / np.linalg.norm(X[0])
    mean = ref
    aligned = X
    for _ in range(max_iter):
        A, t = align_similarity(X, np.broadcast_to(mean, X.shape))
        aligned = apply_similarity(A, t, X)
        new = aligned.mean(axis=0)
        new -= new.mean(axis=0)
        A0, t0 = align_similarity(new, ref)
        new = apply_similarity(A0, t0, new)
        new /= np.linalg.norm(new)
        change = np.linalg.norm(new - mean)
        mean = new
        if change < tol:
            break
    A, t = align_similarity(X, np.broadcast_to(mean, X.shape))
    return apply_similarity(A, t, X), mean
