"""Gradient training of the emotion network: the seed's backpropagation baseline (§6 A, Table 1).

Full-batch or mini-batch gradient descent with learning rate η and momentum (the seed varies η in
0.1–0.4 and 1–4 hidden layers), or Adam. Gradients are the analytic ones of
:func:`~._network.loss_and_grad`. Early stopping keeps the weights with the best validation MAE.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ._network import DIFFERENTIABLE, Architecture, forward, loss_and_grad

__all__ = ["BPSettings", "BPResult", "glorot_init", "run_backprop"]

#: ``sgd`` (gradient descent with momentum) and ``adam``
OPTIMIZERS = ("sgd", "adam")


@dataclass(frozen=True)
class BPSettings:
    """What :func:`run_backprop` reads: the ``bp_*`` keys of ``[train]``, built (and checked) by
    :attr:`~._settings.TrainSettings.bp`, e.g. ``TrainSettings(bp_lr=0.1).bp``.

    Parameters
    ----------
    optimizer : {"sgd", "adam"}
        ``sgd`` is gradient descent with momentum ``v <- m v - η g``, ``w <- w + v``.
    lr : float
        η > 0.
    momentum : float
        In [0, 1); sgd only.
    batch : int
        Mini-batch size; 0 = full batch.
    epochs : int
        Maximum passes over the training set.
    patience : int
        Stop after this many epochs without a better validation MAE (0: never).
    loss : {"l1", "l2"}
    time_budget : float
        Stop after this many seconds (0: no limit).
    """

    optimizer: str
    lr: float
    momentum: float
    batch: int
    epochs: int
    patience: int
    loss: str
    time_budget: float


@dataclass
class BPResult:
    """Outcome of :func:`run_backprop` (curves per epoch, entry 0 = the initial weights)."""

    weights: np.ndarray
    train_curve: np.ndarray
    val_curve: np.ndarray
    time_curve: np.ndarray
    epochs: int
    stopped: str


def glorot_init(arch: Architecture, rng: np.random.Generator) -> np.ndarray:
    """Flat ``(D,)`` float64: Glorot-uniform weights ``±sqrt(6 / (n_in + n_out))``, zero biases."""
    w = np.zeros(arch.n_weights)
    for a, b, o, i in arch.blocks:
        m = w[a:b].reshape(o, i + 1)
        lim = np.sqrt(6.0 / (i + o))
        m[:, :-1] = rng.uniform(-lim, lim, size=(o, i))
    return w


def _mae(arch: Architecture, w: np.ndarray, X: np.ndarray, y: np.ndarray) -> float:
    return float(np.mean(np.abs(forward(arch, w, X, clip=True) - y)))


def run_backprop(arch: Architecture, X: np.ndarray, y: np.ndarray, settings: BPSettings,
                 rng: np.random.Generator, *, val: tuple[np.ndarray, np.ndarray] | None = None,
                 w0: np.ndarray | None = None,
                 callback: Callable[[int, float, float], None] | None = None) -> BPResult:
    """Train by backpropagation.

    Parameters
    ----------
    arch : Architecture
        Differentiable activation (tanh or sigmoid).
    X : ndarray, shape (n, F)
        Standardised training features.
    y : ndarray, shape (n,)
    settings : BPSettings
    rng : numpy.random.Generator
        Initial weights (unless ``w0``) and mini-batch order.
    val : (X_val (m, F), y_val (m,)), optional
        Early stopping on validation MAE of the clipped level.
    w0 : ndarray, shape (D,), optional
        Start here (the hybrid's DE winner) instead of a Glorot initialisation.
    callback : callable, optional
        ``callback(epoch, train_loss, val_mae)``.

    Returns
    -------
    BPResult
        ``weights`` float32; ``train_curve`` is the full training-set loss after each epoch.
    """
    s = settings
    if arch.activation not in DIFFERENTIABLE:
        raise ConfigError(f"activation {arch.activation!r} has no gradient: backprop and hybrid "
                          f"need one of {', '.join(DIFFERENTIABLE)}")
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n = X.shape[0]
    w = glorot_init(arch, rng) if w0 is None else np.array(w0, dtype=np.float64)
    batch = n if int(s.batch) == 0 or int(s.batch) >= n else int(s.batch)
    v = np.zeros_like(w)
    m2 = np.zeros_like(w)
    beta1, beta2, eps = 0.9, 0.999, 1e-8
    step = 0
    t0 = time.perf_counter()
    train_curve = [loss_and_grad(arch, w, X, y, s.loss)[0]]
    val_curve = [_mae(arch, w, *val) if val is not None else float("nan")]
    time_curve = [0.0]
    best_w, best_val, since = w.copy(), val_curve[0], 0
    stopped = "epochs"
    epoch = 0
    for epoch in range(1, int(s.epochs) + 1):
        order = rng.permutation(n) if batch < n else None
        for start in range(0, n, batch):
            idx = slice(None) if order is None else order[start:start + batch]
            _, g = loss_and_grad(arch, w, X[idx], y[idx], s.loss)
            step += 1
            if s.optimizer == "sgd":
                v *= s.momentum
                v -= s.lr * g
                w += v
            else:
                v *= beta1
                v += (1 - beta1) * g
                m2 *= beta2
                m2 += (1 - beta2) * g * g
                w -= s.lr * (v / (1 - beta1 ** step)) / (np.sqrt(m2 / (1 - beta2 ** step)) + eps)
        if not np.all(np.isfinite(w)):
            stopped = "diverged"
            break
        train_curve.append(loss_and_grad(arch, w, X, y, s.loss)[0])
        vm = _mae(arch, w, *val) if val is not None else float("nan")
        val_curve.append(vm)
        time_curve.append(time.perf_counter() - t0)
        if callback is not None:
            callback(epoch, train_curve[-1], vm)
        if val is not None:
            if vm < best_val:
                best_w, best_val, since = w.copy(), vm, 0
            else:
                since += 1
                if s.patience and since >= s.patience:
                    stopped = "patience"
                    break
        if s.time_budget and time_curve[-1] >= s.time_budget:
            stopped = "time"
            break
    if val is None:
        best_w = w if np.all(np.isfinite(w)) else best_w
    return BPResult(weights=best_w.astype(np.float32), train_curve=np.asarray(train_curve),
                    val_curve=np.asarray(val_curve), time_curve=np.asarray(time_curve),
                    epochs=epoch, stopped=stopped)
