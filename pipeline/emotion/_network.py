"""The feed-forward emotion-level network (seed 000, §3 D, Fig. 8): layout, passes, gradients.

The network maps standardised AAM features to a continuous emotion level. Its weights and biases
are held as one flat vector so that Differential Evolution (Equ. 15) can treat them as a point in
R^D; :class:`Architecture` says how the vector is cut into layers.

Flat layout, per layer ``l`` with ``n_in`` inputs and ``n_out`` units: a block of
``n_out * (n_in + 1)`` numbers, the row-major ``(n_out, n_in + 1)`` matrix whose last column is the
bias. Storing each unit's weights *and* bias in one row lets the population pass feed the first
layer of every individual, as it lies in the population array, to a GEMM against the features with
a row of ones appended (:func:`population_forward`).

The output unit is linear; its value ``z`` is mapped to the level by ``LEVEL_MID + LEVEL_HALF * z``
(= ``3 + 2 z``, so ``z`` in [-1, 1] spans the scale) and clipped to [1, 5] on prediction. Training
losses use the unclipped level, whose gradient does not vanish outside [1, 5]; the L1 loss of the
unclipped level bounds that of the clipped one from above since labels lie in [1, 5].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

__all__ = [
    "ACTIVATIONS",
    "LEVEL_MID",
    "LEVEL_HALF",
    "Architecture",
    "PassBuffers",
    "forward",
    "loss_and_grad",
    "population_forward",
    "population_loss",
]

LEVEL_MID = 3.0
LEVEL_HALF = 2.0
LEVEL_MIN, LEVEL_MAX = 1.0, 5.0

#: ``tanh``, ``sigmoid`` and ``threshold``: the seed (§3 D) notes that DE permits a "linear
#: threshold" activation, which backpropagation cannot use. We read it as Mitchell's linear
#: threshold unit (the CMU code the seed ported): +1 where the weighted sum is >= +0, else -1.
ACTIVATIONS = ("tanh", "sigmoid", "threshold")
DIFFERENTIABLE = ("tanh", "sigmoid")
LOSSES = ("l1", "l2")


@dataclass(frozen=True)
class Architecture:
    """Sizes and activation of a feed-forward network.

    Parameters
    ----------
    n_inputs : int
        Number of input features F.
    hidden : tuple of int
        Units per hidden layer, 1 to 4 layers (the seed's Table 1 range).
    activation : str
        One of :data:`ACTIVATIONS`, used by every hidden layer.
    """

    n_inputs: int
    hidden: tuple[int, ...]
    activation: str = "tanh"

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        if int(self.n_inputs) < 1:
            raise ConfigError(f"network needs at least one input feature, got {self.n_inputs}")
        if not 1 <= len(self.hidden) <= 4:
            raise ConfigError(f"layers must be 1..4 hidden layers, got {len(self.hidden)}")
        if any(h < 1 for h in self.hidden):
            raise ConfigError(f"units per hidden layer must be >= 1, got {list(self.hidden)}")
        if self.activation not in ACTIVATIONS:
            raise ConfigError(f"activation must be one of {', '.join(ACTIVATIONS)}, "
                              f"got {self.activation!r}")

    @property
    def sizes(self) -> tuple[int, ...]:
        """``(F, h1, ..., hL, 1)``."""
        return (int(self.n_inputs), *self.hidden, 1)

    @property
    def blocks(self) -> list[tuple[int, int, int, int]]:
        """Per layer ``(start, stop, n_out, n_in)`` of its ``(n_out, n_in + 1)`` block."""
        out, start = [], 0
        for n_in, n_out in zip(self.sizes[:-1], self.sizes[1:]):
            stop = start + n_out * (n_in + 1)
            out.append((start, stop, n_out, n_in))
            start = stop
        return out

    @property
    def n_weights(self) -> int:
        """Length D of the flat weight vector."""
        return self.blocks[-1][1]

    def unpack(self, w: np.ndarray) -> list[np.ndarray]:
        """Views of the per-layer ``(n_out, n_in + 1)`` matrices of a flat vector ``(D,)``."""
        w = np.asarray(w)
        if w.shape != (self.n_weights,):
            raise ConfigError(f"weight vector has shape {w.shape}, architecture needs "
                              f"({self.n_weights},)")
        return [w[a:b].reshape(o, i + 1) for a, b, o, i in self.blocks]

    def layer_of(self) -> np.ndarray:
        """``(D,)`` int: the layer index of every weight (0 = first hidden layer)."""
        idx = np.empty(self.n_weights, dtype=np.int32)
        for layer, (a, b, _, _) in enumerate(self.blocks):
            idx[a:b] = layer
        return idx

    def to_dict(self) -> dict:
        return {"n_inputs": int(self.n_inputs), "hidden": list(self.hidden),
                "activation": self.activation}


def _act(name: str, a: np.ndarray) -> np.ndarray:
    """Apply activation ``name`` in place to ``a`` and return it."""
    if name == "tanh":
        return np.tanh(a, out=a)
    if name == "sigmoid":
        # 1/(1+e^-a) = (1 + tanh(a/2)) / 2: numpy's SIMD tanh, and no overflow warnings.
        a *= 0.5
        np.tanh(a, out=a)
        a += 1.0
        a *= 0.5
        return a
    # threshold: +1 / -1 by the sign of the weighted sum (Mitchell's linear threshold unit); one
    # in-place pass. An exact +0 counts as positive (a measure-zero event for real weights).
    return np.copysign(np.ones((), dtype=a.dtype), a, out=a)


def _act_grad_from_output(name: str, out: np.ndarray) -> np.ndarray:
    """Derivative of the activation expressed through its output."""
    if name == "tanh":
        return 1.0 - out * out
    if name == "sigmoid":
        return out * (1.0 - out)
    raise ConfigError(f"activation {name!r} has no gradient: backpropagation needs "
                      f"one of {', '.join(DIFFERENTIABLE)} (DE accepts {name!r})")


def forward(arch: Architecture, w: np.ndarray, X: np.ndarray, *, clip: bool = True) -> np.ndarray:
    """Emotion level of one network for every row of ``X``.

    Parameters
    ----------
    arch : Architecture
    w : ndarray, shape (D,)
        Flat weights (its dtype sets the arithmetic precision).
    X : ndarray, shape (n, F)
        Standardised features.
    clip : bool
        Clip to [1, 5] (prediction) or not (training loss).

    Returns
    -------
    ndarray, shape (n,)
    """
    a = np.asarray(X, dtype=w.dtype)
    mats = arch.unpack(w)
    for k, m in enumerate(mats):
        z = a @ m[:, :-1].T
        z += m[:, -1]
        a = z if k == len(mats) - 1 else _act(arch.activation, z)
    level = LEVEL_MID + LEVEL_HALF * a[:, 0]
    return np.clip(level, LEVEL_MIN, LEVEL_MAX) if clip else level


def loss_and_grad(arch: Architecture, w: np.ndarray, X: np.ndarray, y: np.ndarray,
                  loss: str = "l1") -> tuple[float, np.ndarray]:
    """Training loss of one network and its analytic gradient (backpropagation).

    ``l1`` is the seed's norm-1 error (§6 A: mean ``|level - y|``), ``l2`` the mean squared error,
    both of the unclipped level. At ``level == y`` the L1 subgradient 0 is used.

    Parameters
    ----------
    arch : Architecture
        Must use a differentiable activation.
    w : ndarray, shape (D,)
    X : ndarray, shape (n, F)
    y : ndarray, shape (n,)
    loss : {"l1", "l2"}

    Returns
    -------
    loss : float
    grad : ndarray, shape (D,), same dtype as ``w``
    """
    if loss not in LOSSES:
        raise ConfigError(f"loss must be 'l1' or 'l2', got {loss!r}")
    if arch.activation not in DIFFERENTIABLE:
        _act_grad_from_output(arch.activation, np.zeros(1))  # raises the explanatory error
    mats = arch.unpack(w)
    acts = [np.asarray(X, dtype=w.dtype)]
    for k, m in enumerate(mats):
        z = acts[-1] @ m[:, :-1].T
        z += m[:, -1]
        acts.append(z if k == len(mats) - 1 else _act(arch.activation, z))
    n = X.shape[0]
    r = LEVEL_MID + LEVEL_HALF * acts[-1][:, 0] - y.astype(w.dtype, copy=False)
    if loss == "l1":
        value = float(np.mean(np.abs(r)))
        d_level = np.sign(r) / n
    else:
        value = float(np.mean(r * r))
        d_level = 2.0 * r / n
    delta = (LEVEL_HALF * d_level)[:, None].astype(w.dtype, copy=False)  # d loss / d z_out
    grad = np.empty_like(w)
    for k in range(len(mats) - 1, -1, -1):
        a, b, _, _ = arch.blocks[k]
        g = grad[a:b].reshape(mats[k].shape)
        g[:, :-1] = delta.T @ acts[k]
        g[:, -1] = delta.sum(axis=0)
        if k:
            delta = (delta @ mats[k][:, :-1]) * _act_grad_from_output(arch.activation, acts[k])
    return value, grad


class PassBuffers:
    """Reusable work arrays for :func:`population_forward` / :func:`population_loss`.

    A DE run evaluates a population of the same shape every generation; handing the same
    ``PassBuffers`` to every call keeps the big ``(P*h1, n)`` first-layer activations (1.9 MB at
    NP 50, 20 units, 480 samples) and the smaller per-layer arrays allocated once instead of
    freshly mapped (and page-faulted) per generation. Results are bit-identical to a pass without
    buffers; an array returned by a pass that used buffers is overwritten by the next such pass.
    """

    def __init__(self) -> None:
        self._arrays: dict[str, np.ndarray] = {}

    def get(self, name: str, shape: tuple[int, ...], dtype) -> np.ndarray:
        """The array called ``name`` with this shape and dtype (allocated on first use)."""
        a = self._arrays.get(name)
        if a is None or a.shape != shape or a.dtype != dtype:
            a = np.empty(shape, dtype=dtype)
            self._arrays[name] = a
        return a


def population_forward(arch: Architecture, pop: np.ndarray, X1T: np.ndarray, *,
                       buffers: PassBuffers | None = None) -> np.ndarray:
    """Unclipped levels of a whole population in one batched pass.

    Every layer is a population-batched matmul (numpy loops over individuals in C, one BLAS call
    each); the first layer's bias rides on the row of ones in ``X1T``, so it is one
    ``(h1, F+1) @ (F+1, n)`` GEMM per individual straight from the population's rows. There is no
    Python loop over individuals.

    Parameters
    ----------
    arch : Architecture
    pop : ndarray, shape (P, D), float32, C-contiguous
    X1T : ndarray, shape (F + 1, n), float32
        Transposed standardised features with a last row of ones (:func:`augment_T`).
    buffers : PassBuffers, optional
        Work arrays reused across calls (DE passes the same one every generation).

    Returns
    -------
    ndarray, shape (P, n)
        Unclipped levels. With ``buffers`` it is a view of a work array, valid until the next pass
        with the same buffers.
    """
    if buffers is None:
        buffers = PassBuffers()
    P = pop.shape[0]
    n = X1T.shape[1]
    dtype = np.result_type(pop.dtype, X1T.dtype)
    blocks = arch.blocks
    a0, b0, h, f = blocks[0]
    if len(blocks) == 1:  # no hidden layer is impossible (Architecture forbids it); kept general
        raise ConfigError("network needs a hidden layer")
    # First layer as a population-batched matmul over the strided (P, h, F+1) view of the
    # population: numpy runs one (h, F+1) @ (F+1, n) BLAS GEMM per individual in C. Measured here
    # (NP 50, 20 units, 480 samples) it is ~7% faster than one (P*h, F+1) GEMM on a contiguous
    # copy of the first-layer blocks (each individual's (h, n) block stays in cache), needs no
    # copy, and gives bit-identical results.
    w1 = pop[:, a0:b0].reshape(P, h, f + 1)
    z1 = np.matmul(w1, X1T, out=buffers.get("z0", (P, h, n), dtype))
    act = _act(arch.activation, z1)
    for k in range(1, len(blocks)):
        a, b, o, i = blocks[k]
        m = pop[:, a:b].reshape(P, o, i + 1)
        z = np.matmul(m[:, :, :-1], act, out=buffers.get(f"z{k}", (P, o, n), dtype))  # (P, o, n)
        z += m[:, :, -1:]
        act = z if k == len(blocks) - 1 else _act(arch.activation, z)
    out = act[:, 0, :]
    out *= LEVEL_HALF
    out += LEVEL_MID
    return out


def augment_T(X: np.ndarray, dtype=np.float32) -> np.ndarray:
    """``(F + 1, n)`` C-contiguous: ``X`` transposed with a row of ones appended (bias input)."""
    X = np.asarray(X)
    out = np.empty((X.shape[1] + 1, X.shape[0]), dtype=dtype)
    out[:-1] = X.T
    out[-1] = 1.0
    return out


def population_loss(arch: Architecture, pop: np.ndarray, X1T: np.ndarray, y: np.ndarray,
                    loss: str = "l1", *, buffers: PassBuffers | None = None) -> np.ndarray:
    """Training loss of every individual: ``(P,)`` mean L1 or L2 error of the unclipped level.

    ``y`` is ``(n,)`` in the dtype of ``pop``; ``buffers`` as in :func:`population_forward` (the
    returned ``(P,)`` array is always new).
    """
    out = population_forward(arch, pop, X1T, buffers=buffers)
    out -= y
    if loss == "l1":
        np.abs(out, out=out)
    else:
        np.square(out, out=out)
    return out.mean(axis=1)
