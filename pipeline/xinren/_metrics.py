r"""Evaluation metrics of Sec. VII: FK deviations (Eq. 19), servo deviation RMSE_C and the
sequential indicators G^S, G^T, G^D of Zhu et al. [45].

Reading of the garbled parts:

* Eq. (19) prints the same average for ``RMSE_S(k)`` (over points) and ``RMSE_i`` (over samples),
  yet Table III gives them different confidence intervals; we take the shape deviation as the root
  *mean square* over the 48 points of sample ``k`` (as its name says),
  ``RMSE_S(k) = sqrt(1/n sum_i |p_ik - p^_ik|^2)``, and the position deviation as printed,
  ``RMSE_i = 1/q sum_k |p_ik - p^_ik|``.
* ``F(x, b) = exp(-x^2 / b)`` needs a dimensionless ``x`` for ``b_S = 0.3``, ``b_T = 0.5`` to mean
  anything, but the unit is not given. We express displacements in units of the performer's peak
  mean displacement in the sequence, ``D = max_t 1/n sum_i d^H_i(t)`` (at least 1 px), so
  ``x = 0.3`` means "30 % of the expression's size". The nose tip (the alignment reference, zero
  displacement by construction) is left out of the average over points.
* ``L`` is read as the number of frames of the series (``t_1 .. t_L``); ``G^T`` starts at the
  second frame and ``G^D`` at the third.
* All three are reported in percent, as in Table V.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ._layout import NOSE_TIP, N_POINTS

__all__ = ["fk_deviations", "rmse_c", "similarity_metrics", "hop_rate"]


def fk_deviations(actual: np.ndarray, predicted: np.ndarray) -> dict[str, np.ndarray]:
    """Eq. (19) and the normalised per-axis deviations of Fig. 4 / Table IV.

    Parameters
    ----------
    actual, predicted : ndarray, shape (q, 48, 2)

    Returns
    -------
    dict
        ``shape`` (q,) RMSE_S(k) px; ``position`` (48,) RMSE_i px; ``x`` (48,) and ``y`` (48,)
        mean absolute horizontal / vertical deviation in px (divide by w, h for Fig. 4).
    """
    a = np.asarray(actual, dtype=float)
    p = np.asarray(predicted, dtype=float)
    if a.shape != p.shape or a.ndim != 3:
        raise InputError(f"fk_deviations: shapes differ or are not (q, 48, 2): {a.shape} {p.shape}")
    e = p - a
    dist = np.linalg.norm(e, axis=-1)
    return {"shape": np.sqrt(np.mean(dist**2, axis=1)), "position": dist.mean(axis=0),
            "x": np.abs(e[..., 0]).mean(axis=0), "y": np.abs(e[..., 1]).mean(axis=0)}


def rmse_c(estimated: np.ndarray, actual: np.ndarray) -> np.ndarray:
    """Per-servo deviation ``RMSE^C_j = 1/M sum_k |c^_jk - c_jk| / 255`` (a fraction), (7,)."""
    e = np.asarray(estimated, dtype=float)
    a = np.asarray(actual, dtype=float)
    if e.shape != a.shape or e.ndim != 2 or e.shape[1] != 7:
        raise InputError(f"rmse_c: expected two (M, 7) arrays, got {e.shape} and {a.shape}")
    return np.mean(np.abs(e - a) / 255.0, axis=0)


def hop_rate(servos: np.ndarray, t_d: float = 10.0) -> float:
    """Fraction of (frame, servo) pairs with an unsmooth hop ``||dc_t| - |dc_{t-1}|| > T_D``."""
    c = np.asarray(servos, dtype=float)
    if len(c) < 3:
        return 0.0
    v = np.abs(np.diff(c, axis=0))
    return float(np.mean(np.abs(np.diff(v, axis=0)) > t_d))


def similarity_metrics(human48: np.ndarray, robot48: np.ndarray, servos: np.ndarray,
                       b_s: float = 0.3, b_t: float = 0.5, t_d: float = 10.0,
                       human0: np.ndarray | None = None,
                       robot0: np.ndarray | None = None) -> dict[str, float]:
    """Space-similarity ``G^S``, time-similarity ``G^T`` and movement smoothness ``G^D`` (percent).

    Parameters
    ----------
    human48 : ndarray, shape (T, 48, 2)
        The performer's shapes (retargeted targets ``S*(t)``).
    robot48 : ndarray, shape (T, 48, 2)
        The robot's tracked, aligned shapes while imitating.
    servos : ndarray, shape (T, 7)
        The robot's commands.
    b_s, b_t, t_d : float
        ``b_S = 0.3``, ``b_T = 0.5``, ``T_D = 10`` in the seed.
    human0, robot0 : ndarray, shape (48, 2), optional
        Initial positions; default the first frame of each sequence.

    Returns
    -------
    dict
        ``G_S``, ``G_T``, ``G_D`` in percent (100 = identical / perfectly smooth).
    """
    h = np.asarray(human48, dtype=float)
    r = np.asarray(robot48, dtype=float)
    c = np.asarray(servos, dtype=float)
    if h.ndim != 3 or h.shape[1:] != (N_POINTS, 2) or r.shape != h.shape:
        raise InputError(f"similarity_metrics: need two (T, 48, 2) arrays, got {h.shape}, {r.shape}")
    if c.shape != (len(h), 7):
        raise InputError(f"similarity_metrics: servos must be ({len(h)}, 7), got {c.shape}")
    if len(h) < 3:
        raise InputError("similarity_metrics: need at least 3 frames")
    for name, arr in (("human48", h), ("robot48", r), ("servos", c)):
        if not np.all(np.isfinite(arr)):
            raise InputError(f"similarity_metrics: {name} contains NaN or inf")
    if min(b_s, b_t) <= 0 or t_d < 0:
        raise InputError("similarity_metrics: b_S and b_T must be > 0 and T_D >= 0")
    h0 = h[0] if human0 is None else np.asarray(human0, dtype=float)
    r0 = r[0] if robot0 is None else np.asarray(robot0, dtype=float)
    keep = np.arange(N_POINTS) != NOSE_TIP
    dh = np.linalg.norm(h - h0, axis=-1)[:, keep]
    dr = np.linalg.norm(r - r0, axis=-1)[:, keep]
    scale = max(float(dh.mean(axis=1).max()), 1.0)
    xs = (dh - dr) / scale
    xt = (np.diff(dh, axis=0) - np.diff(dr, axis=0)) / scale
    g_s = float(np.mean(np.exp(-xs**2 / b_s)))
    g_t = float(np.mean(np.exp(-xt**2 / b_t)))
    g_d = 1.0 - hop_rate(c, t_d)
    return {"G_S": 100.0 * g_s, "G_T": 100.0 * g_t, "G_D": 100.0 * g_d}
