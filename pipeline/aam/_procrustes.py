"""Generalised Procrustes analysis (the shape normalisation of Equ. 1), on the shared similarity
transforms of :mod:`emoreact.pipeline._similarity`."""

from __future__ import annotations

import numpy as np

from .._similarity import align_similarity, apply_similarity, invert_similarity, similarity_params

__all__ = ["align_similarity", "apply_similarity", "generalised_procrustes", "invert_similarity",
           "similarity_params"]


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
