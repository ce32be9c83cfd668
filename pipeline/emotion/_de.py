"""Differential Evolution over the network's flat weight vector (seed 000 §3 C, Equ. 15).

DE/rand/1/bin: for every target ``x_i`` three other members are drawn at random and the mutant
``u_i = x_r3 + F (x_r1 - x_r2)`` (Equ. 15) is crossed with ``x_i`` binomially (each component from
``u_i`` with probability CR, one random component always), and the trial replaces ``x_i`` when its
loss is not worse (one-to-one selection, the "lowest cost vector is taken as the member for the next
generation" of §3 C). The whole population is evaluated in one batched float32 pass
(:func:`~._network.population_loss`).

The seed's Table 2 includes a population of 3, for which rand/1 cannot draw three members distinct
from the target: with ``NP = 3`` the difference pair ``r1, r2`` is the two other members in random
order and the base ``r3`` is drawn from all three with replacement (it may be the target itself).
Sweeps mark that cell.

Random stream, per generation: F (with dithering); every 32nd generation (``DONOR_BLOCK``) the
donors of the next 32 (:func:`select_donors`, one ``integers`` call); then the crossover
(:func:`binomial_crossover`: raw 64-bit outputs of the bit generator split into 16-bit numbers,
then ``integers`` for j_rand). The distributions are the textbook ones; the draws were re-laid for
speed (a key matrix per generation, and ``rng.bytes`` for the crossover, before), so a seed gives
other, equally valid, runs than with the first version.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from ._network import Architecture, PassBuffers, population_forward, population_loss

#: Generations whose donors :func:`run_de` draws in one :func:`select_donors` call: the ~20 small
#: vector operations cost as much for 32 generations as for one.
DONOR_BLOCK = 32

__all__ = ["DESettings", "DEResult", "binomial_crossover", "initial_population", "run_de",
           "select_donors"]


@dataclass(frozen=True)
class DESettings:
    """What :func:`run_de` reads: the ``de_*`` keys of ``[train]``, built (and checked) by
    :attr:`~._settings.TrainSettings.de`, e.g. ``TrainSettings(de_population=20).de``.

    Parameters
    ----------
    population : int
        NP >= 3.
    generations : int
        Maximum number of generations (>= 0; 0 evaluates the initial population only).
    F : float
        Differential weight in (0, 2]; ignored when ``dither`` is given.
    CR : float
        Crossover probability in [0, 1].
    dither : tuple of float or None
        ``(lo, hi)``: draw F uniformly in [lo, hi) once per generation.
    init : tuple of float
        Half-width of the uniform initial range per layer (first hidden layer first; the last
        value repeats for deeper layers).
    bound : float
        Mutants are clipped to [-bound, bound] (scipy instead re-samples an out-of-box component
        uniformly; clipping keeps the step direction); 0 disables the box.
    patience : int
        Stop after this many generations without a better validation error (0: never).
    loss : {"l1", "l2"}
    time_budget : float
        Stop after this many seconds (0: no limit) — for equal-wall-clock comparisons. With a
        budget the number of generations, hence the result, depends on the machine's speed.
    """

    population: int
    generations: int
    F: float
    CR: float
    dither: tuple[float, float] | None
    init: tuple[float, ...]
    bound: float
    patience: int
    loss: str
    time_budget: float


@dataclass
class DEResult:
    """Outcome of :func:`run_de`.

    Attributes
    ----------
    weights : ndarray, shape (D,), float32
        The returned individual: best validation error seen (best training loss without val).
    train_curve, val_curve : ndarray, shape (G + 1,)
        Best training loss of the population, and the validation MAE (clipped level) of that
        best individual, per generation (entry 0: the initial population). val is NaN without val.
    time_curve : ndarray, shape (G + 1,)
        Seconds since the start.
    generations : int
        Generations run.
    evaluations : int
        Network evaluations (individuals x passes over the training set).
    stopped : str
        ``"generations"``, ``"patience"`` or ``"time"``.
    """

    weights: np.ndarray
    train_curve: np.ndarray
    val_curve: np.ndarray
    time_curve: np.ndarray
    generations: int
    evaluations: int
    stopped: str
    population: np.ndarray = field(repr=False, default=None)
    population_loss: np.ndarray = field(repr=False, default=None)


def initial_population(arch: Architecture, settings: DESettings,
                       rng: np.random.Generator) -> np.ndarray:
    """``(NP, D)`` float32, uniform in ``±init[layer]`` per layer (last value repeating)."""
    half = np.array([settings.init[min(k, len(settings.init) - 1)]
                     for k in arch.layer_of()], dtype=np.float32)
    u = rng.random((settings.population, arch.n_weights), dtype=np.float32)
    return ((2.0 * u - 1.0) * half).astype(np.float32)


def select_donors(P: int, rng: np.random.Generator, generations: int | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices ``r1, r2, r3`` (each ``(P,)``, or ``(generations, P)`` for a block of generations)
    for DE/rand/1, mutually distinct and distinct from the target when ``P >= 4``; the ``P == 3``
    rule is in the module docstring."""
    shape = (P,) if generations is None else (int(generations), P)
    i = np.arange(P)  # the targets; broadcasts over a leading generation axis
    if P >= 4:
        # Sequential sampling without replacement in one draw: r1 uniform over the P-1 members
        # other than the target i, r2 over the P-2 left, r3 over the P-3 left; a draw in [0, P-k)
        # becomes a member index by stepping over the k excluded indices in increasing order.
        # Uniform over ordered triples; ~20 small vector operations, no (P, P) key matrix.
        u = rng.integers(0, np.array([P - 1, P - 2, P - 3]), size=(*shape, 3))
        r1, r2, r3 = np.moveaxis(u, -1, 0).copy()  # contiguous index rows for take()
        r1 += r1 >= i
        lo, hi = np.minimum(i, r1), np.maximum(i, r1)
        r2 += r2 >= lo
        r2 += r2 >= hi
        s0, s2 = np.minimum(lo, r2), np.maximum(hi, r2)
        r3 += r3 >= s0
        r3 += r3 >= lo + hi + r2 - s0 - s2  # the middle one of {i, r1, r2}
        r3 += r3 >= s2
        return r1, r2, r3
    flip = rng.random(shape) < 0.5
    r1 = (i + np.where(flip, 1, 2)) % P
    r2 = (i + np.where(flip, 2, 1)) % P
    r3 = rng.integers(0, P, size=shape)
    return r1, r2, r3


def binomial_crossover(trial: np.ndarray, pop: np.ndarray, CR: float,
                       rng: np.random.Generator, *, work: np.ndarray | None = None) -> np.ndarray:
    """Binomial crossover in place: ``trial`` keeps its (mutant) component with probability CR,
    else takes the target's from ``pop``; one random component per row (j_rand) always mutates.

    CR is applied to 1/65536: component ``j`` mutates when a uniform 16-bit number is below
    ``round(CR * 65536)`` (CR = 1: all mutate; CR = 0: only j_rand). The 16-bit numbers are the raw
    64-bit outputs of ``rng``'s bit generator, four per output — a quarter of the draws and none
    of the copies of ``rng.bytes`` — and the choice is a branch-free bit select on the float32
    words (``pop ^ ((pop ^ trial) & mask)``), so it is exact and does not depend on the mask.

    Parameters
    ----------
    trial : ndarray, shape (P, D), float32, C-contiguous
        Mutants on entry, trial vectors on return.
    pop : ndarray, shape (P, D), float32, C-contiguous
        Targets.
    CR : float
        Crossover probability in [0, 1].
    rng : numpy.random.Generator
    work : ndarray, shape (P, D), int32, optional
        Scratch for the mask (reused across generations by :func:`run_de`).

    Returns
    -------
    ndarray, shape (P, D), int32
        The mask: -1 where the component came from the mutant, 0 where from the target.
    """
    P, D = trial.shape
    if work is None:
        work = np.empty((P, D), dtype=np.int32)
    r16 = rng.bit_generator.random_raw((P * D + 3) // 4).view(np.uint16)[:P * D].reshape(P, D)
    # (r16 - T) >> 31 is -1 (all bits set) exactly where r16 < T: the mutate mask, no branches.
    np.subtract(r16, np.int32(int(round(float(CR) * 65536))), out=work, dtype=np.int32)
    np.right_shift(work, 31, out=work)
    work[np.arange(P), rng.integers(0, D, size=P)] = -1  # j_rand
    t, p = trial.view(np.int32), pop.view(np.int32)
    np.bitwise_xor(t, p, out=t)
    np.bitwise_and(t, work, out=t)
    np.bitwise_xor(t, p, out=t)
    return work


def run_de(arch: Architecture, X1T: np.ndarray, y: np.ndarray, settings: DESettings,
           rng: np.random.Generator, *, val: tuple[np.ndarray, np.ndarray] | None = None,
           population: np.ndarray | None = None,
           callback: Callable[[int, float, float], None] | None = None) -> DEResult:
    """Train the network's weights and biases by DE/rand/1/bin (Equ. 15).

    Parameters
    ----------
    arch : Architecture
    X1T : ndarray, shape (F + 1, n), float32
        Training features, transposed with a row of ones (:func:`~._network.augment_T`).
    y : ndarray, shape (n,), float32
        Training levels.
    settings : DESettings
    rng : numpy.random.Generator
        The only source of randomness: same state, same result.
    val : (X1T_val, y_val), optional
        Validation split for early stopping (MAE of the clipped level of the best individual).
    population : ndarray, shape (NP, D), optional
        Initial population (default :func:`initial_population`).
    callback : callable, optional
        ``callback(generation, best_train_loss, val_mae)`` after every generation.

    Returns
    -------
    DEResult
    """
    s = settings
    P, D = s.population, arch.n_weights
    y = np.asarray(y, dtype=np.float32)
    pop = initial_population(arch, s, rng) if population is None else \
        np.array(population, dtype=np.float32, order="C")
    if pop.shape != (P, D):
        raise ConfigError(f"initial population has shape {pop.shape}, expected {(P, D)}")
    t0 = time.perf_counter()
    buffers = PassBuffers()  # the pass's work arrays, reused every generation
    cost = population_loss(arch, pop, X1T, y, s.loss, buffers=buffers)
    evaluations = P
    lo, hi = (-s.bound, s.bound) if s.bound else (None, None)
    trial = np.empty_like(pop)
    donor = np.empty_like(pop)
    mask = np.empty((P, D), dtype=np.int32)

    val_buffers = PassBuffers()

    def val_mae(w: np.ndarray) -> float:
        if val is None:
            return float("nan")
        lev = population_forward(arch, w[None, :], val[0], buffers=val_buffers)[0]
        np.clip(lev, 1.0, 5.0, out=lev)
        return float(np.mean(np.abs(lev - val[1])))

    best = int(np.argmin(cost))
    train_curve = [float(cost[best])]
    val_curve = [val_mae(pop[best])]
    time_curve = [time.perf_counter() - t0]
    best_val = val_curve[0]
    best_w = pop[best].copy()
    since_best = 0
    stopped = "generations"
    g = 0
    for g in range(1, s.generations + 1):
        F = float(s.F) if s.dither is None else float(rng.uniform(*s.dither))
        k = (g - 1) % DONOR_BLOCK
        if k == 0:  # donors for the next DONOR_BLOCK generations in one go
            R1, R2, R3 = select_donors(P, rng, min(DONOR_BLOCK, s.generations - g + 1))
        r1, r2, r3 = R1[k], R2[k], R3[k]
        # Equ. 15 into preallocated buffers: u = x_r3 + F (x_r1 - x_r2). mode="clip" (the indices
        # are in range anyway) lets take() write straight into `out`; the default "raise" copies
        # through a temporary, 5x slower.
        np.take(pop, r1, axis=0, out=trial, mode="clip")
        np.take(pop, r2, axis=0, out=donor, mode="clip")
        trial -= donor
        trial *= np.float32(F)
        np.take(pop, r3, axis=0, out=donor, mode="clip")
        trial += donor
        if lo is not None:
            np.clip(trial, lo, hi, out=trial)
        binomial_crossover(trial, pop, s.CR, rng, work=mask)
        trial_cost = population_loss(arch, trial, X1T, y, s.loss, buffers=buffers)
        evaluations += P
        better = trial_cost <= cost
        pop[better] = trial[better]
        cost[better] = trial_cost[better]
        best = int(np.argmin(cost))
        v = val_mae(pop[best]) if val is not None else float("nan")
        train_curve.append(float(cost[best]))
        val_curve.append(v)
        time_curve.append(time.perf_counter() - t0)
        if callback is not None:
            callback(g, train_curve[-1], v)
        if val is not None:
            if v < best_val:
                best_val, best_w, since_best = v, pop[best].copy(), 0
            else:
                since_best += 1
                if s.patience and since_best >= s.patience:
                    stopped = "patience"
                    break
        if s.time_budget and time_curve[-1] >= s.time_budget:
            stopped = "time"
            break
    else:
        g = s.generations
    if val is None:
        best_w = pop[int(np.argmin(cost))].copy()
    return DEResult(weights=best_w, train_curve=np.asarray(train_curve),
                    val_curve=np.asarray(val_curve), time_curve=np.asarray(time_curve),
                    generations=g, evaluations=evaluations, stopped=stopped,
                    population=pop, population_loss=cost)
