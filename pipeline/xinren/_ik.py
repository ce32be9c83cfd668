r"""Inverse kinematics with instantaneous similarity and movement smoothness (seed Sec. V, Alg. 2).

Trajectory predictor (Eq. 10-13). The last ``d`` servo vectors ``C(t - kT)``, ``k = 1..d``, are
fitted per servo by a polynomial of degree ``P`` in least squares and extrapolated to ``t``:
``Phi*(t) = U^T R (R^T R)^{-1} u^T``. Polynomial fitting is shift-invariant, so the times are taken
relative to ``t`` in frame units (``t_k = -k``, ``u = (1, 0, ..., 0)``) instead of absolute seconds,
which gives the same ``Phi*`` without the ill-conditioned powers of large ``t``; the weights
``w = u R^+`` (``R^+`` the pseudo-inverse) are computed once, so ``Phi* = sum_k w_k C(t - kT)``.

Target (Eq. 14). The printed target uses norms, but its gradient (Eq. 17) is that of squared norms;
we use squared norms throughout,

``J(C) = g ||S*(t) - Psi(S0, C0, C)||^2 + (1 - g) ||C - Phi*(t)||^2,  0 <= c_j <= 255``

with gradient ``-2 g (dPsi/dC)^T (S* - Psi) + 2 (1 - g) (C - Phi*)`` (Eq. 17 prints the second
term with a minus sign and without the 2, which we read as a typesetting slip). ``S*`` is in px,
``C`` in servo units, both unnormalised, as in the paper.

Solvers.

``penalty`` — the paper's: the exterior penalty of Eq. (15), read as the usual quadratic penalty
``phi = J + r_k sum_j [max(0, c_j - 255)^2 + max(0, -c_j)^2]`` (the printed form is garbled; its
gradient in Eq. 17 only makes sense for this reading), with ``r_k = 2^k`` for ``k = 1, 2, ...``,
each minimised by gradient descent ``C <- C - gamma grad phi`` (Eq. 16) from the previous ``k``'s
solution until the step is below ``epsilon`` (1e-4, Sec. VII); ``k`` grows until the iterate is
feasible to ``feas_tol`` (Eq. 18), and the result is finally clipped into [0, 255]. A constant
``gamma`` diverges once ``2 gamma r_k > 2``, so outside the feasible domain the step is
``gamma / (1 + 2 gamma r_k)``.

``gn`` — the default: ``J`` is a sum of squares, so a bounded Levenberg-Marquardt (Gauss-Newton)
iteration on its residuals with the analytic FK Jacobian converges in a few steps; a step is
projected into [0, 255] and servos held at a bound by the gradient are fixed for that step.

``lbfgsb`` — the same ``J`` with the same analytic gradient, bounds handled directly by
:func:`scipy.optimize.minimize` (``method="L-BFGS-B"``), warm-started from ``Phi*``.

Algorithm 2: for the first ``d`` frames there is no history, so ``C*`` minimises the shape term
alone (``g = 1``); afterwards ``Phi*`` comes from the robot's own last ``d`` outputs.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError, InputError
from ._fk import FKModel
from ._layout import N_POINTS
from ._settings import IK_SOLVERS, XinrenSettings

__all__ = ["IK_SOLVERS", "predictor_weights", "predict_servo", "ik_objective", "solve_ik",
           "solve_ik_batch", "imitate"]


def predictor_weights(d: int, p: int) -> np.ndarray:
    """Weights ``w`` (d,) with ``Phi*(t) = sum_k w_k C(t - k)`` (Eq. 11-13, times relative to t).

    ``w[0]`` multiplies ``C(t - 1)``, ``w[d-1]`` multiplies ``C(t - d)``.
    """
    if p < 0 or d < p + 1:
        raise ConfigError(f"need window d >= poly_degree P + 1 (got d={d}, P={p})")
    tk = -np.arange(1, d + 1, dtype=float)
    r = np.vander(tk, p + 1, increasing=True)  # rows (1, t_k, ..., t_k^P), Eq. (12)
    u = np.zeros(p + 1)
    u[0] = 1.0  # u = (1, t, ..., t^P) at t = 0
    return u @ np.linalg.pinv(r)


def predict_servo(history: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``Phi*(t)`` from ``history`` (d, 7), most recent first, clipped into the servo range."""
    return np.clip(weights @ history, 0.0, 255.0)


def ik_objective(fk: FKModel, c: np.ndarray, target: np.ndarray, phi: np.ndarray | None,
                 g: float, shape_scale: float = 1.0, servo_scale: float = 1.0,
                 eta: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``J`` and ``dJ/dC`` of Eq. (14)/(17) for one or many problems.

    Parameters
    ----------
    c : ndarray, shape (7,) or (N, 7)
    target : ndarray, shape (96,) or (N, 96)
        Flattened ``S*``.
    phi : ndarray, shape (7,) or (N, 7), or None (shape term only)
    g : float
    shape_scale, servo_scale : float
        Units of the two terms (px and servo counts), see the module docstring.
    eta : float, optional
        Smoothing of the energy model's signed root (see :meth:`FKModel.value_and_jacobian`).

    Returns
    -------
    value : float or ndarray (N,)
    gradient : ndarray, like ``c``
    """
    psi, jac = fk.value_and_jacobian(c, eta)
    r = (target - psi) / shape_scale
    val = g * np.sum(r * r, axis=-1)
    grad = (-2.0 * g / shape_scale) * np.einsum("...lj,...l->...j", jac, r)
    if phi is not None and g < 1.0:
        dc = (c - phi) / servo_scale
        val = val + (1.0 - g) * np.sum(dc * dc, axis=-1)
        grad = grad + (2.0 * (1.0 - g) / servo_scale) * dc
    return val, grad


def _safe_start(fk: FKModel, x0: np.ndarray) -> np.ndarray:
    # The energy model is not differentiable where c_j = c_j0 (its Jacobian column vanishes there),
    # so a start exactly at rest would never move that servo: nudge such channels by half a unit.
    x = np.clip(np.array(x0, dtype=float), 0.0, 255.0)
    near = np.abs(x - fk.c0) < 0.5
    x[near] = np.clip(fk.c0[near] + 0.5, 0.0, 255.0)
    return x


def _lbfgsb(fk, target, phi, g, x0, st: XinrenSettings):
    from scipy.optimize import minimize  # here: scipy.optimize is ~0.2 s of react's start-up

    res = minimize(lambda c: ik_objective(fk, c, target, phi, g, st.shape_scale, st.servo_scale,
                                          st.sqrt_eta), x0, jac=True,
                   method="L-BFGS-B", bounds=[(0.0, 255.0)] * x0.shape[-1],
                   options={"maxiter": int(st.lbfgsb_max_iter), "ftol": 1e-10, "gtol": 1e-6})
    return np.clip(res.x, 0.0, 255.0), int(res.nit)


_LAM_MAX = 1e8  # the damping past which a Levenberg-Marquardt iteration gives up


def _lm_tail(ev, hf, dg, rhs, x, free, lam, f, target, phi, ws, wc2):
    """The rest of one Levenberg-Marquardt iteration after a rejected first trial, batched.

    The trials would go on at ``lam, 4 lam, 16 lam, ...`` up to ``_LAM_MAX`` until one lowers
    ``J``; near convergence none does, and evaluating them one by one is most of the solver's
    time. Here the systems of every remaining trial are solved in one stacked call and the FK
    model is evaluated at every trial point in another (row ``k`` bit-identical to trial ``k``
    alone), and so is ``J`` (the residuals' dot products as a stack of the same BLAS calls, the
    smoothness sums as row reductions), then the first trial that lowers ``J`` is taken, as the
    sequential loop would.

    Parameters
    ----------
    ev : FKEvaluator
    hf : ndarray, shape (m, m)
        Gauss-Newton Hessian of the free servos; ``dg`` (m,) its diagonal + 1e-9.
    rhs : ndarray, shape (m,)
        Minus the gradient on the free servos.
    x : ndarray, shape (7,)
        Current point; ``free`` (7,) bool, or None when every servo is free.
    lam : float
        Damping of the first remaining trial; ``f`` the current ``J``.
    target, phi, ws, wc2
        As in :func:`_gn`: ``S*`` (96,), ``Phi*`` (7,) or None, the weights of the two terms.

    Returns
    -------
    None when one of the damped systems is singular (the caller goes on one trial at a time,
    whose recovery from a singular system is the reference); else
    ``(k, lams, xs, states, fn, r)``: ``k`` the taken trial (-1: none, the iteration gives
    up), ``lams`` every trial's damping, ``xs`` (K, 7) their points, ``states`` their FK
    states, ``fn`` and ``r`` (96,) the taken trial's ``J`` and residuals.
    """
    lams = [lam]
    while True:
        lam *= 4.0
        if lam > _LAM_MAX:
            break
        lams.append(lam)
    m = len(hf)
    k_n = len(lams)
    a = np.repeat(hf[None], k_n, axis=0)
    a.reshape(k_n, -1)[:, :: m + 1] += np.array(lams)[:, None] * dg
    try:
        sol = np.linalg.solve(a, np.broadcast_to(rhs[:, None], (k_n, m, 1)))[:, :, 0]
    except np.linalg.LinAlgError:
        return None
    if free is None:
        steps = sol
    else:
        steps = np.zeros((k_n, len(x)))
        steps[:, free] = sol
    xs = (x + steps).clip(0.0, 255.0)
    psis, states = ev.values(xs)
    r = ws * (target - psis)
    fn = np.matmul(r[:, None, :], r[:, :, None])[:, 0, 0]
    fn = fn + (wc2 * np.add.reduce((xs - phi) ** 2, axis=1) if wc2 else 0.0)
    lower = np.flatnonzero(fn <= f)
    if not lower.size:
        return -1, lams, xs, states, None, None
    k = int(lower[0])
    return k, lams, xs, states, fn[k], r[k]


def _gn(fk, target, phi, g, x0, st: XinrenSettings):
    """Bounded Levenberg-Marquardt on the residuals of J (projected steps, active bounds fixed).

    Per frame this runs a few iterations of about five trial steps each on 7 servos and 96
    residuals, so its cost is numpy's per-call overhead, not arithmetic. Hence: the FK Jacobian
    is only finished where a trial is accepted (:class:`~._fk.FKEvaluator`), the shape
    residuals of the accepted point are reused for the gradient, the constant ``(1 - g)`` block
    of the Hessian is formed once, bound tests and step lengths use Python floats, and after a
    rejected first trial the remaining trials of the iteration are evaluated together
    (:func:`_lm_tail`). Every array operation is the one of the plain one-trial-at-a-time
    formulation on the same numbers, so the iterates are bit-identical to it.
    """
    ws = np.sqrt(g) / st.shape_scale
    wc2 = (1.0 - g) / st.servo_scale ** 2 if phi is not None else 0.0
    x = np.array(x0, dtype=float)
    ev = fk.ik_evaluator(float(st.sqrt_eta))
    tol = float(st.gn_tol)
    n = x.shape[0]
    h_servo = wc2 * np.eye(n)  # Gauss-Newton Hessian of the smoothness term, constant

    def cost(psi, c):
        # J at c and the weighted shape residuals (kept: the gradient needs them if c is taken)
        r = ws * (target - psi)
        return r @ r + (wc2 * np.add.reduce((c - phi) ** 2) if wc2 else 0.0), r

    psi, state = ev.value(x)
    f, r = cost(psi, x)
    lam = 1e-3
    it = 0
    for it in range(1, int(st.gn_max_iter) + 1):
        jr = ws * ev.jacobian(state)
        h = jr.T @ jr
        h += h_servo
        grad = -(jr.T @ r) + (wc2 * (x - phi) if wc2 else 0.0)
        xl = x.tolist()
        if min(xl) > 0.0 and max(xl) < 255.0:  # no servo at a bound: all free (NaN goes below)
            free = None
        else:
            free = ~(((x <= 0.0) & (grad > 0)) | ((x >= 255.0) & (grad < 0)))
            if not free.any():
                break
            if free.all():
                free = None
        if free is None:
            hf, rhs = h, -grad
        else:
            hf, rhs = h[free][:, free], -grad[free]
            step = np.zeros_like(x)
        dg = hf.diagonal() + 1e-9
        m = len(hf)
        first = True
        done = False
        while True:
            if not first and ev.batched:
                tail = _lm_tail(ev, hf, dg, rhs, x, free, lam, f, target, phi, ws, wc2)
                if tail is not None:
                    k, lams, xs, states, fn, rn = tail
                    if k < 0:
                        done = True
                        break
                    xn = xs[k].copy()
                    moved = max(abs(u - v) for u, v in zip(xn.tolist(), xl))
                    small = f - fn <= 1e-10 * max(f, 1e-12)
                    x, state, f, r = xn, ev.state_of(states, k), fn, rn
                    lam = max(lams[k] / 3.0, 1e-9)
                    done = moved < tol or small
                    break
            a = hf.copy()
            diag = a.reshape(-1)[:: m + 1]  # a view of a's diagonal
            diag += lam * dg
            try:
                sol = np.linalg.solve(a, rhs)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            if free is None:
                step = sol
            else:
                step[free] = sol
            xn = (x + step).clip(0.0, 255.0)
            psin, staten = ev.value(xn)
            fn, rn = cost(psin, xn)
            if fn <= f:
                moved = max(abs(u - v) for u, v in zip(xn.tolist(), xl))
                small = f - fn <= 1e-10 * max(f, 1e-12)
                x, state, f, r = xn, staten, fn, rn
                lam = max(lam / 3.0, 1e-9)
                done = moved < tol or small
                break
            lam *= 4.0
            if lam > _LAM_MAX:
                done = True
                break
            first = False
        if done:
            break
    return x, it


def _penalty_gd(fk, target, phi, g, x0, st: XinrenSettings):
    """Eq. (15)-(18), batched: every row of ``x0`` is an independent problem."""
    c = np.atleast_2d(np.array(x0, dtype=float))
    tgt = np.atleast_2d(target)
    ph = None if phi is None else np.atleast_2d(phi)
    gamma, eps = float(st.gamma), float(st.epsilon)
    active = np.ones(len(c), dtype=bool)
    iters = 0
    for k in range(1, int(st.max_penalty_rounds) + 1):
        r_k = 2.0**k
        moving = active.copy()
        for _ in range(int(st.max_inner)):
            if not moving.any():
                break
            idx = np.flatnonzero(moving)
            cc = c[idx]
            _, grad = ik_objective(fk, cc, tgt[idx], None if ph is None else ph[idx], g,
                                   st.shape_scale, st.servo_scale, st.sqrt_eta)
            over, under = np.maximum(cc - 255.0, 0.0), np.maximum(-cc, 0.0)
            outside = (over > 0) | (under > 0)
            grad = grad + 2.0 * r_k * (over - under)
            step_size = np.where(outside.any(axis=1, keepdims=True),
                                 gamma / (1.0 + 2.0 * gamma * r_k), gamma)
            step = step_size * grad
            c[idx] = cc - step
            iters += 1
            moving[idx] = np.linalg.norm(step, axis=1) >= eps
        viol = np.maximum(np.maximum(c - 255.0, 0.0), np.maximum(-c, 0.0)).max(axis=1)
        active &= viol > float(st.feas_tol)
        if not active.any():
            break
    out = np.clip(c, 0.0, 255.0)
    return (out[0] if np.ndim(x0) == 1 else out), iters


def _settings(settings: XinrenSettings | None) -> XinrenSettings:
    if settings is None:
        return XinrenSettings()
    if not isinstance(settings, XinrenSettings):
        raise ConfigError(f"the IK needs XinrenSettings, got {type(settings).__name__}")
    return settings


def solve_ik(fk: FKModel, target: np.ndarray, phi: np.ndarray | None, g: float,
             x0: np.ndarray, settings: XinrenSettings | None = None) -> tuple[np.ndarray, int]:
    """Solve Eq. (14) for one frame.

    Parameters
    ----------
    fk : FKModel
    target : ndarray, shape (48, 2) or (96,)
        ``S*(t)`` aligned to ``S0``.
    phi : ndarray, shape (7,), or None
        ``Phi*(t)``; None solves the shape term alone (Eq. 9).
    g : float
        Weight of the shape term (``settings.g`` is not used here: Algorithm 2 passes 1 for the
        frames without history).
    x0 : ndarray, shape (7,)
        Starting point.
    settings : XinrenSettings, optional
        ``solver`` and its options (``shape_scale``, ``servo_scale``, ``sqrt_eta``,
        ``gn_max_iter``, ...); default the ``[xinren]`` defaults.

    Returns
    -------
    servos : ndarray, shape (7,), in [0, 255]
    iterations : int
    """
    st = _settings(settings)
    tgt = np.asarray(target, dtype=float).reshape(-1)
    x = _safe_start(fk, x0)
    if st.solver == "gn":
        return _gn(fk, tgt, phi, g, x, st)
    if st.solver == "lbfgsb":
        return _lbfgsb(fk, tgt, phi, g, x, st)
    return _penalty_gd(fk, tgt, phi, g, x, st)


def solve_ik_batch(fk: FKModel, targets: np.ndarray, phis: np.ndarray | None, g: float,
                   x0: np.ndarray, settings: XinrenSettings | None = None) -> np.ndarray:
    """Solve many independent frames (e.g. the seed's test set T1) as :func:`solve_ik` does.

    Parameters
    ----------
    targets : ndarray, shape (N, 48, 2) or (N, 96)
    phis : ndarray, shape (N, 7), or None
    g : float
    x0 : ndarray, shape (N, 7)
    settings : XinrenSettings, optional

    Returns
    -------
    ndarray, shape (N, 7)
    """
    st = _settings(settings)
    tg = np.asarray(targets, dtype=float).reshape(len(targets), -1)
    x = np.array([_safe_start(fk, r) for r in np.atleast_2d(x0)])
    if st.solver == "penalty":
        return _penalty_gd(fk, tg, phis, g, x, st)[0]
    one = _gn if st.solver == "gn" else _lbfgsb
    return np.array([one(fk, tg[i], None if phis is None else phis[i], g, x[i], st)[0]
                     for i in range(len(tg))])


def _check_targets(targets48: np.ndarray) -> np.ndarray:
    t = np.asarray(targets48, dtype=float)
    if t.ndim != 3 or t.shape[1:] != (N_POINTS, 2):
        raise InputError(f"targets48: expected shape (T, 48, 2), got {t.shape}")
    if len(t) == 0:
        raise InputError("targets48: empty sequence")
    if not np.all(np.isfinite(t)):
        raise InputError("targets48: contains NaN or inf")
    return t


def imitate(fk: FKModel, targets48: np.ndarray, settings: XinrenSettings | None = None, *,
            c_start: np.ndarray | None = None, return_iterations: bool = False):
    """Algorithm 2: the servo sequence that imitates a sequence of target shapes.

    Parameters
    ----------
    fk : FKModel
        Usually the energy model from :func:`load_fk`.
    targets48 : ndarray, shape (T, 48, 2)
        Target shapes ``S*(t)`` already in the robot's frame (e.g. from
        :func:`retarget_68_to_48`).
    settings : XinrenSettings, optional
        ``g`` (default 0.6), ``poly_degree`` P (1), ``window`` d (10), ``solver`` ("gn",
        "lbfgsb" or "penalty") and the solver's options; default the ``[xinren]`` defaults.
    c_start : ndarray, shape (7,), optional
        Where the servos are before the first frame (default ``C0``).
    return_iterations : bool
        Also return the solver iterations per frame, (T,) int.

    Returns
    -------
    servos : ndarray, shape (T, 7)
        Commands in [0, 255].
    """
    st = _settings(settings)
    t48 = _check_targets(targets48)
    d = int(st.window)
    w = predictor_weights(d, int(st.poly_degree))
    g = float(st.g)
    out = np.empty((len(t48), 7))
    iters = np.zeros(len(t48), dtype=np.int64)
    prev = fk.c0.copy() if c_start is None else np.asarray(c_start, dtype=float)
    for t in range(len(t48)):
        if t < d:
            c, it = solve_ik(fk, t48[t], None, 1.0, prev, st)
        else:
            phi = predict_servo(out[t - d:t][::-1], w)
            c, it = solve_ik(fk, t48[t], phi, g, phi, st)
        out[t], iters[t] = c, it
        prev = c
    return (out, iters) if return_iterations else out
