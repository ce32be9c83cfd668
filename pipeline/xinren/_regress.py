r"""Well-posed linear least squares for the FK study and the IK comparators (issue 12).

Every linear regression of the XIN-REN study goes through :func:`least_squares`: the energy
model's ``A`` (Eq. 5-7), the linear and cubic FK comparators of Table II (and with them the
Trovato comparator of Table V, whose FK is the cubic model) and the Jaeckel comparator's inverse
map ``C = C0 + b + W (S - S0)``. It solves ``X B = Y`` for ``B`` (F, T) as follows.

1. **Constant inputs are dropped.** A design column that takes one value over all samples (other
   than the designated intercept column) carries no information and is collinear with the
   intercept; its coefficients are set to 0. After the similarity alignment onto ``S0`` the nose
   tip is exactly fixed (:func:`~._align.align_to`), so its two coordinates are such columns in
   the Jaeckel design: with them in, ordinary least squares put coefficients of 2.2e12 counts
   per px on them.
2. **Collinear directions are cut.** The rest is solved by :func:`scipy.linalg.lstsq` (LAPACK
   ``gelsd``: an SVD of ``X``) with ``cond = rcond``: singular values below ``rcond`` times the
   largest are treated as zero, which gives the minimum-norm solution in the directions the data
   determine. The alignment's least-squares rotation makes one more linear combination of the
   aligned coordinates vanish (``sum_p (x_p - x_nose) x (y_p - y_nose) = 0`` against ``S0``, up
   to float32 rounding), a singular value 1e-7 of the largest: cut with ``rcond = 1e-6``
   (``[xinren] lstsq_rcond``); the next singular value of that design is 1e-2 of the largest.
3. **The condition number is reported**: :attr:`LeastSquares.condition`, ``s_max / s_min`` over
   the singular values kept — the conditioning of the system actually solved (the relative error
   of the coefficients is at most about this times the relative error of the data) — and
   :attr:`LeastSquares.design_condition`, the same ratio for the design as given (infinite when
   it is singular).

The design columns are used in their natural units (servo energies and monomials of
``(c - c0)/255`` in [-1, 1], shape displacements in px, an intercept of 1), which are of the same
order, so the relative cut-off and the condition numbers need no column scaling. A design that
needs neither step is solved exactly as by a plain ``gelsd`` call, so the well-conditioned fits
(the energy, linear and cubic FK models: condition numbers 4, 5 and 130) give the same bits as
before.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from ..errors import InputError

__all__ = ["LeastSquares", "least_squares", "ridge_condition"]


@dataclass(frozen=True)
class LeastSquares:
    """A solved least-squares problem ``X B = Y`` and how well it was posed.

    Attributes
    ----------
    coef : ndarray, shape (F, T)
        ``B``; rows of dropped inputs are 0.
    dropped : tuple of int
        Design columns dropped as constant.
    rank : int
        Singular values kept (of the design without the dropped columns).
    condition : float
        ``s_max / s_min`` of the singular values kept.
    design_condition : float
        ``s_max / s_min`` of the design as given (``inf`` when singular).
    rcond : float
        The relative cut-off used.
    """

    coef: np.ndarray
    dropped: tuple[int, ...] = ()
    rank: int = 0
    condition: float = 1.0
    design_condition: float = 1.0
    rcond: float = 0.0

    def record(self) -> dict[str, Any]:
        """The fit's conditioning as the artefacts store it (JSON-able)."""
        return {"condition": float(self.condition),
                "design_condition": float(self.design_condition),
                "rank": int(self.rank), "inputs": int(self.coef.shape[0]),
                "dropped": [int(i) for i in self.dropped], "rcond": float(self.rcond)}


def _ratio(sv: np.ndarray) -> float:
    """``s_max / s_min`` of singular values (``inf`` if the smallest is 0)."""
    if sv.size == 0:
        return float("nan")
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")


def constant_columns(x: np.ndarray, keep: int | None = None) -> np.ndarray:
    """Indices of the columns of ``x`` (N, F) that take a single value (``keep`` excepted)."""
    const = np.all(x == x[:1], axis=0)
    if keep is not None:
        const[keep] = False
    return np.flatnonzero(const)


def least_squares(x: np.ndarray, y: np.ndarray, *, rcond: float,
                  intercept: int | None = None) -> LeastSquares:
    """Solve ``X B = Y`` with constant inputs dropped and collinear directions cut.

    Parameters
    ----------
    x : ndarray, shape (N, F)
        Design matrix.
    y : ndarray, shape (N, T)
        Targets.
    rcond : float
        Singular values below ``rcond`` times the largest are treated as zero, in (0, 1).
    intercept : int, optional
        The design's intercept column (all ones), never dropped.

    Returns
    -------
    LeastSquares

    Raises
    ------
    InputError
        Fewer samples than inputs, or a design without any non-constant input.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    n, f = x.shape
    if n < f:
        raise InputError(f"least squares: {n} samples for {f} inputs")
    drop = constant_columns(x, intercept)
    if drop.size == f:
        raise InputError("least squares: every input is constant over the samples")
    kept = np.setdiff1d(np.arange(f), drop)
    xs = x if drop.size == 0 else x[:, kept]
    sol, _, rank, sv = scipy.linalg.lstsq(xs, y, cond=rcond, lapack_driver="gelsd",
                                          check_finite=False)
    if drop.size == 0:
        coef, design = sol, _ratio(sv)
    else:
        coef = np.zeros((f, y.shape[1]))
        coef[kept] = sol
        design = _ratio(np.linalg.svd(x, compute_uv=False))
    return LeastSquares(coef=coef, dropped=tuple(int(i) for i in drop), rank=int(rank),
                        condition=_ratio(sv[:rank]), design_condition=design, rcond=float(rcond))


def ridge_condition(design: np.ndarray, penalty: np.ndarray) -> tuple[float, float]:
    r"""Condition numbers of a ridge-regularised least-squares problem.

    For ``min_B ||X B - Y||^2 / (2N) + sum_i penalty_i ||B_i||^2 / 2`` the normal matrix is
    ``H = X^T X / N + diag(penalty)``; the square root of its condition number,
    ``sqrt(lambda_max(H) / lambda_min(H))``, is comparable with a design's ``s_max / s_min``
    (which it is for ``penalty = 0``).

    Parameters
    ----------
    design : ndarray, shape (N, F)
    penalty : ndarray, shape (F,)
        Weight decay per column, >= 0 (0 for an unpenalised intercept).

    Returns
    -------
    (regularised, unregularised) : tuple of float
    """
    x = np.asarray(design, dtype=float)
    gram = x.T @ x / len(x)
    out = []
    for h in (gram + np.diag(np.asarray(penalty, dtype=float)), gram):
        ev = np.linalg.eigvalsh(h)
        out.append(float(np.sqrt(ev[-1] / ev[0])) if ev[0] > 0 else float("inf"))
    return out[0], out[1]
