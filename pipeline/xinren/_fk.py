r"""Forward-kinematics (FK) models from servo commands ``C`` (7) to shapes ``S`` (48 x 2).

The proposed model is the seed's energy model (Sec. IV):

* mechanical energy of the servos ``E^C_j = sgn(c_j - c_j0) (c_j - c_j0)^2`` (Eq. 2),
* potential energy of the points ``E^x_i = sgn(x_i - x_i0)(x_i - x_i0)^2`` and the same for ``y``,
* ``E^S = A E^C`` (Eq. 3), fitted by multiple linear regression ``A = Y^T X (X^T X)^{-1}``
  (Eq. 5-7) — solved here with :func:`scipy.linalg.lstsq` (an SVD-based least-squares solve of
  ``X A^T = Y``, the same minimiser without forming the inverse; :func:`~._regress.least_squares`
  drops constant inputs, cuts collinear directions and reports the condition number),
* the decoupled FK ``S = S0 + sgn(alpha_l E^C) sqrt(|alpha_l E^C|)`` (Eq. 8).

Internally ``E^C`` uses ``(c - c0)/255`` so that ``X`` is well scaled; :attr:`FKModel.A_paper`
gives ``A`` in the paper's units (px^2 per servo-unit^2). The signed square root is evaluated as
``z / sqrt(|z| + eta)`` (``eta = 1e-8`` px^2), which equals ``sgn(z) sqrt|z|`` to 1e-6 relative
for any ``|z| > 0.01`` px^2 and has the continuous derivative ``(|z|/2 + eta)/(|z| + eta)^{3/2}``
that the IK gradient of Eq. (17) needs.

Comparators (Table II): a first-order linear model ``S = S0 + b + W (C - C0)``; a back-propagation
network as in [33] (one tanh hidden layer, trained on the shape's principal components with the
back-propagated gradient by L-BFGS); and a cubic polynomial model (all monomials of ``(C-C0)/255``
up to total degree 3, 120 terms). Every model gives its analytic Jacobian ``dS/dC``.

Conditioning (issue 12). Each fitted model says how well its fit was posed in :attr:`FKModel.fit`:
for the three linear regressions the :meth:`~._regress.LeastSquares.record` of
:func:`~._regress.least_squares` (condition number, rank, dropped inputs); for the BP network,
which is ridge-regularised by its weight decay ``bp_l2``, the condition number of its output
layer's regularised least-squares problem at the fitted hidden layer
(:func:`~._regress.ridge_condition`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ArtefactError, ConfigError, InputError
from ._layout import N_POINTS
from ._regress import least_squares, ridge_condition
from ._settings import XinrenSettings

__all__ = ["FKModel", "FKEvaluator", "FK_KINDS", "fit_fk_model", "energy_features",
           "check_samples"]

FK_KINDS = ("energy", "linear", "bp", "cubic")
_ETA = 1e-8
_SCALE = 255.0


def check_samples(c: np.ndarray, s: np.ndarray, what: str = "samples") -> tuple[np.ndarray, np.ndarray]:
    """Validate an (K, 7) servo array and a (K, 48, 2) shape array; raise InputError on problems."""
    c = np.asarray(c, dtype=float)
    s = np.asarray(s, dtype=float)
    if c.ndim != 2 or c.shape[1] != 7:
        raise InputError(f"{what}: servo array must be (K, 7), got {c.shape}")
    if s.shape != (c.shape[0], N_POINTS, 2):
        raise InputError(f"{what}: shape array must be ({c.shape[0]}, 48, 2), got {s.shape}")
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(s))):
        raise InputError(f"{what}: contains NaN or inf")
    if np.any(c < 0) or np.any(c > 255):
        raise InputError(f"{what}: servo values outside [0, 255]")
    return c, s


def energy_features(c: np.ndarray, c0: np.ndarray) -> np.ndarray:
    """``E^C`` of Eq. (2) in scaled units: ``sgn(d) d^2`` with ``d = (c - c0)/255``; (N, 7)."""
    d = (np.asarray(c, dtype=float) - c0) / _SCALE
    return d * np.abs(d)


def _signed_sqrt(z: np.ndarray, eta: float = _ETA) -> tuple[np.ndarray, np.ndarray]:
    a = np.abs(z) + eta
    r = np.sqrt(a)
    return z / r, (0.5 * np.abs(z) + _ETA) / (a * r)


def _energy_value(a: np.ndarray, c0: np.ndarray, s0f: np.ndarray, c: np.ndarray,
                  eta: float) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    # Eq. (8) for one servo vector, keeping what the Jacobian needs; the operations are those of
    # _signed_sqrt in the same order, so both give the same bits
    x1 = (c - c0) / _SCALE
    ax = np.abs(x1)
    return _energy_root(s0f, a @ (x1 * ax), ax, eta)


def _energy_root(s0f: np.ndarray, z: np.ndarray, ax: np.ndarray, eta: float
                 ) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    # the signed root of Eq. (8) from z = A (x |x|), elementwise: one servo vector or a stack
    az = np.abs(z)
    aa = az + eta
    r = np.sqrt(aa)
    return s0f + z / r, (ax, az, aa, r)


def _energy_jacobian(a: np.ndarray, aux: tuple[np.ndarray, ...]) -> np.ndarray:
    # the seed's dPsi_l/dc_j below Eq. (17) from _energy_value's intermediates, (96, 7)
    ax, az, aa, r = aux
    dz = (0.5 * az + _ETA) / (aa * r)
    return (dz[:, None] * a) * ((2.0 / _SCALE) * ax)


def _cubic_exponents(m: int = 7, degree: int = 3) -> np.ndarray:
    rows = []
    for deg in range(degree + 1):
        for combo in itertools.combinations_with_replacement(range(m), deg):
            e = np.zeros(m, dtype=np.int64)
            for j in combo:
                e[j] += 1
            rows.append(e)
    return np.array(rows)


_EXP = _cubic_exponents()


def _monomials(x: np.ndarray) -> np.ndarray:
    # x (N, 7) -> (N, 120); powers 0..3 precomputed once
    pw = np.stack([np.ones_like(x), x, x * x, x * x * x], axis=-1)  # (N, 7, 4)
    out = np.ones((x.shape[0], _EXP.shape[0]))
    for j in range(x.shape[1]):
        out *= pw[:, j, _EXP[:, j]]
    return out


def _monomial_jac(x: np.ndarray) -> np.ndarray:
    # x (N, 7) -> d monomials / dx, (N, 120, 7)
    pw = np.stack([np.ones_like(x), x, x * x, x * x * x], axis=-1)  # (N, 7, 4)
    dpw = np.stack([np.zeros_like(x), np.ones_like(x), 2 * x, 3 * x * x], axis=-1)
    cols = np.arange(x.shape[1])[None, :]
    base = pw[:, cols, _EXP]  # (N, 120, 7): x_j^e_j
    dbase = dpw[:, cols, _EXP]
    jac = np.empty((x.shape[0], _EXP.shape[0], x.shape[1]))
    for j in range(x.shape[1]):
        others = np.prod(np.delete(base, j, axis=2), axis=2)
        jac[:, :, j] = dbase[:, :, j] * others
    return jac


@dataclass
class FKModel:
    """A fitted forward-kinematics model ``S = Psi(S0, C0, C)``.

    Attributes
    ----------
    kind : str
        ``"energy"`` (Eq. 7-8), ``"linear"``, ``"bp"`` or ``"cubic"``.
    s0 : ndarray, shape (48, 2)
        Initial shape ``S0`` (px).
    c0 : ndarray, shape (7,)
        Initial servo vector ``C0``.
    params : dict of str to ndarray
        ``energy``: ``A`` (96, 7) in scaled units; ``linear``/``cubic``: ``W`` (F, 96);
        ``bp``: ``W1, b1, W2, b2, mean, comps, scale``.
    fit : dict
        How well the fit was posed (module docstring): ``condition``, ``design_condition`` and,
        for the regressions, ``rank``, ``inputs``, ``dropped``, ``rcond``; for ``bp``,
        ``inputs`` and ``l2``. Empty for a model read from a file (the study keeps it,
        :attr:`~._study.FKModelSet.conditioning`).
    """

    kind: str
    s0: np.ndarray
    c0: np.ndarray
    params: dict[str, np.ndarray] = field(default_factory=dict)
    fit: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in FK_KINDS:
            raise ConfigError(f"unknown FK model kind {self.kind!r} (known: {', '.join(FK_KINDS)})")
        self.s0 = np.asarray(self.s0, dtype=float)
        self.c0 = np.asarray(self.c0, dtype=float)
        self._s0f = self.s0.reshape(-1)

    @property
    def A_paper(self) -> np.ndarray:
        """The energy model's ``A`` (96, 7) in the paper's units (px^2 per servo-unit^2)."""
        if self.kind != "energy":
            raise ConfigError(f"A is defined for the energy model only, not {self.kind!r}")
        return self.params["A"] / _SCALE**2

    # -- evaluation ---------------------------------------------------------------------------
    def predict_flat(self, c: np.ndarray) -> np.ndarray:
        """``S`` flattened as ``(x1, y1, ..., x48, y48)``; ``c`` (N, 7) -> (N, 96)."""
        c = np.atleast_2d(np.asarray(c, dtype=float))
        x = (c - self.c0) / _SCALE
        p = self.params
        if self.kind == "energy":
            z = (x * np.abs(x)) @ p["A"].T
            return self._s0f + _signed_sqrt(z)[0]
        if self.kind == "linear":
            return self._s0f + np.c_[np.ones(len(x)), x] @ p["W"]
        if self.kind == "cubic":
            return self._s0f + _monomials(x) @ p["W"]
        h = np.tanh(x @ p["W1"] + p["b1"])
        return self._s0f + p["mean"] + (h @ p["W2"] + p["b2"]) @ p["comps"]

    def predict(self, c: np.ndarray) -> np.ndarray:
        """Shapes ``(N, 48, 2)`` for servo vectors ``(N, 7)`` (or ``(48, 2)`` for one ``(7,)``)."""
        out = self.predict_flat(c).reshape(-1, N_POINTS, 2)
        return out[0] if np.ndim(c) == 1 else out

    def value_and_jacobian(self, c: np.ndarray,
                           eta: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``Psi(c)`` and its analytic Jacobian ``dPsi/dc``.

        For the energy model this is the seed's ``dPsi_l/dc_j`` below Eq. (17):
        ``a_lj 2|c_j - c_j0| psi'(alpha_l E^C)`` with ``psi'`` the derivative of the signed root.

        Parameters
        ----------
        c : ndarray, shape (7,) or (N, 7)
        eta : float, optional
            Energy model only: smoothing of the signed root in px^2 (default 1e-8). The IK uses a
            larger one (``sqrt_eta``) so that coordinates that hardly move (``|z| ~ 0``, where
            ``sqrt`` has an infinite slope) do not stall the solver; it changes ``Psi`` by less
            than ``sqrt(eta)`` px only where a coordinate moves less than about that.

        Returns
        -------
        value : ndarray, shape (96,) or (N, 96)
        jacobian : ndarray, shape (96, 7) or (N, 96, 7)
        """
        c = np.asarray(c, dtype=float)
        single = c.ndim == 1
        p = self.params
        if single and self.kind == "energy":  # one vector, no broadcasting
            a = p["A"]
            val, aux = _energy_value(a, self.c0, self._s0f, c, _ETA if eta is None else eta)
            return val, _energy_jacobian(a, aux)
        x = (np.atleast_2d(c) - self.c0) / _SCALE
        if self.kind == "energy":
            z = (x * np.abs(x)) @ p["A"].T  # (N, 96)
            val, dz = _signed_sqrt(z, _ETA if eta is None else eta)
            jac = dz[:, :, None] * p["A"][None] * (2.0 * np.abs(x) / _SCALE)[:, None, :]
            val = self._s0f + val
        elif self.kind == "linear":
            w = p["W"]
            val = self._s0f + w[0] + x @ w[1:]
            jac = np.broadcast_to(w[1:].T / _SCALE, (len(x), *w[1:].T.shape))
        elif self.kind == "cubic":
            w = p["W"]
            val = self._s0f + _monomials(x) @ w
            jac = np.einsum("fl,nfj->nlj", w, _monomial_jac(x)) / _SCALE
        else:
            h = np.tanh(x @ p["W1"] + p["b1"])  # (N, H)
            val = self._s0f + p["mean"] + (h @ p["W2"] + p["b2"]) @ p["comps"]
            dh = (1.0 - h * h)[:, :, None] * p["W1"].T[None]  # (N, H, 7)
            m = p["comps"].T @ p["W2"].T  # (96, H)
            jac = np.einsum("lh,nhj->nlj", m, dh) / _SCALE
        if single:
            return val[0], np.asarray(jac[0])
        return val, np.asarray(jac)

    def ik_evaluator(self, eta: float | None = None) -> "FKEvaluator":
        """An :class:`FKEvaluator` of this model for one servo vector at a time (the IK's loop).

        Parameters
        ----------
        eta : float, optional
            As in :meth:`value_and_jacobian`.
        """
        return FKEvaluator(self, _ETA if eta is None else float(eta))

    # -- storage ------------------------------------------------------------------------------
    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """Arrays for :func:`~emoreact.pipeline.artefacts.write_artefact` under ``prefix/``."""
        out = {f"{prefix}/s0": self.s0, f"{prefix}/c0": self.c0}
        out.update({f"{prefix}/{k}": v for k, v in self.params.items()})
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], kind: str, prefix: str | None = None,
                    where: str = "artefact") -> "FKModel":
        prefix = prefix or f"models/{kind}"
        need = {"energy": ["A"], "linear": ["W"], "cubic": ["W"],
                "bp": ["W1", "b1", "W2", "b2", "mean", "comps"]}.get(kind)
        if need is None:
            raise ConfigError(f"unknown FK model kind {kind!r} (known: {', '.join(FK_KINDS)})")
        keys = [f"{prefix}/{k}" for k in ["s0", "c0", *need]]
        missing = [k for k in keys if k not in arrays]
        if missing:
            raise ArtefactError(f"{where}: no FK model {kind!r} (missing {', '.join(missing)})")
        params = {k: np.asarray(arrays[f"{prefix}/{k}"], dtype=float) for k in need}
        if any(not np.all(np.isfinite(v)) for v in params.values()):
            raise ArtefactError(f"{where}: FK model {kind!r} contains NaN")
        return cls(kind, arrays[f"{prefix}/s0"], arrays[f"{prefix}/c0"], params)


class FKEvaluator:
    """``Psi(c)`` now and ``dPsi/dc`` at the same ``c`` later, for one servo vector (7,).

    The IK's Levenberg-Marquardt loop (:func:`~._ik.solve_ik`) evaluates ``Psi`` at every trial
    step but needs the Jacobian only where a step is accepted (about one trial in five on a real
    video), so :meth:`value` returns, next to ``Psi``, the intermediates from which
    :meth:`jacobian` finishes ``dPsi/dc`` without evaluating the model again. The model's arrays
    and ``eta`` are looked up once, when the evaluator is made. Results are bit-identical to
    :meth:`FKModel.value_and_jacobian` (same operations in the same order).

    Parameters
    ----------
    fk : FKModel
    eta : float
        Smoothing of the energy model's signed root (see :meth:`FKModel.value_and_jacobian`).
    """

    __slots__ = ("fk", "eta", "_energy", "_a", "_c0", "_s0f")

    def __init__(self, fk: FKModel, eta: float = _ETA) -> None:
        self.fk = fk
        self.eta = float(eta)
        self._energy = fk.kind == "energy"
        self._a = fk.params["A"] if self._energy else None
        self._c0 = fk.c0
        self._s0f = fk._s0f

    def value(self, c: np.ndarray) -> tuple[np.ndarray, Any]:
        """``Psi(c)`` flattened, (96,), and the state :meth:`jacobian` needs, for ``c`` (7,)."""
        if self._energy:
            return _energy_value(self._a, self._c0, self._s0f, c, self.eta)
        val, jac = self.fk.value_and_jacobian(c, self.eta)  # the comparators: both at once
        return val, jac

    @property
    def batched(self) -> bool:
        """Whether :meth:`values` evaluates many servo vectors in one go (the energy model)."""
        return self._energy

    def values(self, cs: np.ndarray) -> tuple[np.ndarray, Any]:
        """``Psi`` of many servo vectors ``cs`` (k, 7), as :meth:`value` gives each: (k, 96).

        Row ``i`` is bit-identical to ``value(cs[i])`` (elementwise operations, and the
        model's matrix-vector product as a stack of the same BLAS calls), and
        :meth:`state_of` gives its state. Only the energy model evaluates them together
        (:attr:`batched`); the others evaluate row by row.
        """
        cs = np.asarray(cs, dtype=float)
        if not self._energy:
            rows = [self.value(c) for c in cs]
            return np.array([v for v, _ in rows]), [st for _, st in rows]
        x1 = (cs - self._c0) / _SCALE
        ax = np.abs(x1)
        z = np.matmul(self._a, (x1 * ax)[:, :, None])[:, :, 0]
        return _energy_root(self._s0f, z, ax, self.eta)

    def state_of(self, states: Any, i: int) -> Any:
        """The :meth:`value` state of row ``i`` of :meth:`values`."""
        if not self._energy:
            return states[i]
        return tuple(s[i] for s in states)

    def jacobian(self, state: Any) -> np.ndarray:
        """``dPsi/dc`` (96, 7) at the ``c`` whose :meth:`value` returned ``state``."""
        if self._energy:
            return _energy_jacobian(self._a, state)
        return state


# ------------------------------------------------------------------------------------- fitting


def _fit_bp(x: np.ndarray, ds: np.ndarray, rng: np.random.Generator, hidden: int, n_comp: int,
            max_iter: int, l2: float) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    mean = ds.mean(axis=0)
    _, sv, vt = np.linalg.svd(ds - mean, full_matrices=False)
    comps = vt[:n_comp]
    target = (ds - mean) @ comps.T
    scale = target.std(axis=0) + 1e-9
    t = target / scale
    n, m = x.shape
    sizes = [(m, hidden), (hidden,), (hidden, n_comp), (n_comp,)]
    splits = np.cumsum([int(np.prod(s)) for s in sizes])[:-1]

    def unpack(theta: np.ndarray) -> list[np.ndarray]:
        return [a.reshape(s) for a, s in zip(np.split(theta, splits), sizes)]

    def loss(theta: np.ndarray) -> tuple[float, np.ndarray]:
        w1, b1, w2, b2 = unpack(theta)
        h = np.tanh(x @ w1 + b1)
        err = h @ w2 + b2 - t
        f = 0.5 * np.sum(err * err) / n + 0.5 * l2 * (np.sum(w1 * w1) + np.sum(w2 * w2))
        g_out = err / n  # back-propagation of the squared error through both layers
        gw2 = h.T @ g_out + l2 * w2
        gb2 = g_out.sum(0)
        g_h = (g_out @ w2.T) * (1.0 - h * h)
        gw1 = x.T @ g_h + l2 * w1
        gb1 = g_h.sum(0)
        return f, np.concatenate([gw1.ravel(), gb1, gw2.ravel(), gb2])

    theta0 = np.concatenate([
        rng.normal(0, 1.0 / np.sqrt(m), m * hidden) * 4.0, np.zeros(hidden),
        rng.normal(0, 1.0 / np.sqrt(hidden), hidden * n_comp), np.zeros(n_comp)])
    from scipy.optimize import minimize  # only fitting needs it, not react's start-up

    res = minimize(loss, theta0, jac=True, method="L-BFGS-B",
                   options={"maxiter": int(max_iter), "gtol": 1e-10, "ftol": 1e-14})
    w1, b1, w2, b2 = unpack(res.x)
    # the output layer is a ridge regression of the targets on [h, 1] (b2 unpenalised)
    h = np.tanh(x @ w1 + b1)
    cond, design = ridge_condition(np.c_[h, np.ones(n)], np.r_[np.full(hidden, l2), 0.0])
    fit = {"condition": cond, "design_condition": design, "inputs": hidden + 1, "l2": float(l2)}
    return {"W1": w1, "b1": b1, "W2": w2 * scale, "b2": b2 * scale, "mean": mean,
            "comps": comps}, fit


def fit_fk_model(kind: str, c: np.ndarray, s: np.ndarray, s0: np.ndarray, c0: np.ndarray, *,
                 rng: np.random.Generator | None = None,
                 settings: XinrenSettings | None = None) -> FKModel:
    """Fit one FK model on samples (the energy model: Eq. 5-7; the comparators of Table II).

    Parameters
    ----------
    kind : {"energy", "linear", "bp", "cubic"}
    c : ndarray, shape (K, 7)
        Commanded servo vectors, K >= 130.
    s : ndarray, shape (K, 48, 2)
        Aligned tracked shapes.
    s0 : ndarray, shape (48, 2)
    c0 : ndarray, shape (7,)
    rng : numpy.random.Generator, optional
        Initial weights of the BP network (required for ``"bp"``).
    settings : XinrenSettings, optional
        The BP network's ``bp_hidden``, ``bp_components``, ``bp_max_iter``, ``bp_l2``, the
        regressions' ``lstsq_rcond`` (default the ``[xinren]`` defaults).

    Returns
    -------
    FKModel
        With :attr:`FKModel.fit`, the fit's condition number.
    """
    c, s = check_samples(c, s)
    s0 = np.asarray(s0, dtype=float)
    c0 = np.asarray(c0, dtype=float)
    if c.shape[0] < 130:
        raise InputError(f"FK fit needs at least 130 samples, got {c.shape[0]}")
    if kind not in FK_KINDS:
        raise ConfigError(f"unknown FK model kind {kind!r} (known: {', '.join(FK_KINDS)})")
    st = XinrenSettings() if settings is None else settings
    rcond = float(st.lstsq_rcond)
    x = (c - c0) / _SCALE
    ds = s.reshape(len(s), -1) - s0.reshape(-1)
    if kind == "energy":
        # Eq. (5)-(7): X A^T = Y in the least-squares sense, all 96 columns at once (no
        # intercept in Eq. 3: a servo that never moved is a constant input, dropped)
        xe = x * np.abs(x)
        ye = ds * np.abs(ds)
        ls = least_squares(xe, ye, rcond=rcond)
        params, fit = {"A": ls.coef.T}, ls.record()
    elif kind == "linear":
        ls = least_squares(np.c_[np.ones(len(x)), x], ds, rcond=rcond, intercept=0)
        params, fit = {"W": ls.coef}, ls.record()
    elif kind == "cubic":
        ls = least_squares(_monomials(x), ds, rcond=rcond, intercept=0)  # monomial 0 is 1
        params, fit = {"W": ls.coef}, ls.record()
    else:
        if rng is None:
            raise ConfigError("the BP model needs a random generator for its initial weights")
        params, fit = _fit_bp(x, ds, rng, int(st.bp_hidden), int(st.bp_components),
                              int(st.bp_max_iter), float(st.bp_l2))
    return FKModel(kind, s0, c0, params, fit)
