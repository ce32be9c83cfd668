"""One BLAS/OpenMP thread inside the pipeline's stages: the same seed gives the same bits whatever
``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS`` or the machine's core count (issue 12).

Why. OpenBLAS (numpy's, scipy's and OpenCV's bundled copies) and OpenMP split a matrix product,
a factorisation or a reduction over their threads once it is large enough, and add the partial
sums in an order that depends on how many threads there are. A product then changes in its last
bit with the thread count, and iterative or ill-conditioned computations amplify that bit.
Measured on the ``make reproduce`` inputs, each stage run alone with ``OPENBLAS_NUM_THREADS =
OMP_NUM_THREADS = 1`` against ``= 2`` (and unset, 2 cores) on identical inputs:

* ``fit-aam`` differs: every principal component of ``aam.h5`` in its last bits (shape modes
  3e-15), some texture modes with the opposite sign (2 of 31 and 2 of 73) and the combined
  model ``q`` with them, so ``features.h5``'s appearance parameters ``c`` differ by up to 31
  and its landmarks by 3e-4 px;
* ``xinren fit-fk`` differs: the cubic FK in its last bits (5e-14), the BP comparator's L-BFGS
  weights by up to 0.26 and, through them, the FK deviations of Tables II-IV by up to 0.13 px
  (and before issue 12's well-posed fit, the Jaeckel map by 2.9e12); ``xinren imitate`` on such
  an FK then changes Table V;
* ``prepare``, ``train`` (DE, backprop, hybrid), ``xinren collect`` / ``imitate``,
  ``trajectory build`` and ``react`` gave identical artefacts at the default sizes, but they run
  iterative solvers (DE, Adam/SGD, Gauss-Newton IK, inverse-compositional tracking) on products
  that OpenBLAS threads once a network, a population or a batch is larger, so they are limited
  too — which costs one call of about 1 ms per stage.

The thread counts are the environment's, not the run's, so the README's promise (same inputs,
config and ``--seed``, same arrays) needs the stages to fix them themselves; the Makefile's
exports are no longer needed for it (they only keep the code outside the stages, figures and
file writing, single-threaded).

How. :class:`stage_threads` (a context manager, also a decorator) limits every BLAS and OpenMP
library loaded in the process to :data:`STAGE_THREADS` thread(s) with threadpoolctl's
:func:`~threadpoolctl.threadpool_limits`, and restores the previous limits afterwards. The stage
functions carry it (``@stage_threads()``): ``faces.render_dataset``, ``aam.build_and_fit``,
``emotion.train_emotion``, ``xinren.collect_samples`` / ``fit_fk`` / ``evaluate_imitation``,
``hoap3.build_trajectory_library`` and ``react.react_video``. One thread is what ``make
reproduce`` always ran with, so artefacts are bit-identical to the earlier single-thread runs.
For the pipeline's matrices (a few thousand rows by at most a few thousand columns) BLAS threads
bring little: with two threads on a shared two-core machine ``fit-aam`` took 170 s instead of
68 s and ``xinren fit-fk`` 389 s instead of 24 s, the threads of OpenBLAS spinning against each
other and against the other processes.

Notes.

* A BLAS library keeps one thread count for the whole process, so the BLAS limit is held by a
  counter: when stages run concurrently in several threads of one process (a threaded
  scheduler), the first to enter sets it and it stays set until the last has left (BLAS calls
  of other threads meanwhile are single-threaded too). threadpoolctl lets only the thread that
  set OpenBLAS's count change it again, so when the last block closes in another thread the
  limit stays at one thread rather than being restored. OpenMP's count is per thread: each
  block sets and restores its own thread's.
* threadpoolctl only sees libraries already loaded when the block is entered; this module imports
  numpy and ``scipy.linalg`` (each carries its own OpenBLAS), and the stage modules import OpenCV
  and pinocchio at import time, before any stage runs.
* OpenCV's own thread pool (``cv2.setNumThreads``, not governed by these variables) is left
  alone: Haar detection of 600 faces gave identical boxes, in the same order, with 1, 2 and 4
  OpenCV threads.
"""

from __future__ import annotations

import contextlib
import threading

import numpy  # noqa: F401  (loads numpy's OpenBLAS before a limit is set)
import scipy.linalg  # noqa: F401  (and scipy's own copy)
from threadpoolctl import threadpool_limits

__all__ = ["STAGE_THREADS", "stage_threads"]

#: BLAS / OpenMP threads inside an order-sensitive stage
STAGE_THREADS = 1

_lock = threading.Lock()
_depth = 0  # stage blocks open in the process (any thread)
_blas: threadpool_limits | None = None  # the BLAS limit they share
_omp = threading.local()  # each thread's own OpenMP limits, innermost last


class stage_threads(contextlib.ContextDecorator):
    """Run a block (or, as ``@stage_threads()``, a function) with :data:`STAGE_THREADS` BLAS and
    OpenMP threads, restoring the previous limits when the block ends.

    BLAS libraries keep one thread count for the process, so that limit is shared: set by the
    first block to open and restored by the last to close, in whatever thread. OpenMP's thread
    count (``omp_set_num_threads``) belongs to the calling thread, so each block sets and
    restores its own.

    Examples
    --------
    >>> @stage_threads()
    ... def fit(x):
    ...     return x @ x.T
    >>> with stage_threads():
    ...     pass
    """

    def __enter__(self) -> "stage_threads":
        global _depth, _blas
        with _lock:
            if _depth == 0:
                _blas = threadpool_limits(limits=STAGE_THREADS, user_api="blas")
            _depth += 1
        stack = getattr(_omp, "stack", None)
        if stack is None:
            stack = _omp.stack = []
        stack.append(threadpool_limits(limits=STAGE_THREADS, user_api="openmp"))
        return self

    def __exit__(self, *exc: object) -> None:
        global _depth, _blas
        _omp.stack.pop().restore_original_limits()
        with _lock:
            _depth -= 1
            if _depth == 0 and _blas is not None:
                _blas.restore_original_limits()
                _blas = None
