"""Speed of emoreact's DE (seed 000 Equ. 15) against scipy.optimize.differential_evolution.

Same network (60-20-1 tanh), same 480 training samples (the documented random teacher of
``pipeline/emotion/_synthetic.py``), same initial population, NP = 50, F = 0.5, CR = 0.9,
rand1bin, box ±5, same number of generations, ``polish=False``, ``tol=0``; scipy with its default
per-individual evaluation (updating="immediate") and with ``vectorized=True`` (deferred updating,
the same float32 population pass emoreact uses). Single-threaded BLAS. Also a plain large float32
``np.dot`` in the same run, to state the fraction of the machine's single-core GEMM throughput a
DE generation reaches. Prints JSON (and writes bench/results/bench_train.json).

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_train.py [--generations 200] [--repeats 3]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # before numpy is imported: single-threaded BLAS

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy  # noqa: E402
from scipy.optimize import differential_evolution  # noqa: E402

from emoreact.pipeline.emotion import (  # noqa: E402
    Architecture,
    DESettings,
    Standardiser,
    augment_T,
    forward,
    initial_population,
    population_loss,
    run_de,
    teacher_features,
)


def gemm_gflops(n: int = 2048, repeats: int = 5) -> float:
    rng = np.random.default_rng(0)
    a = rng.standard_normal((n, n), dtype=np.float32)
    b = rng.standard_normal((n, n), dtype=np.float32)
    np.dot(a, b)
    best = min(_timed(lambda: np.dot(a, b)) for _ in range(repeats))
    return 2.0 * n**3 / best / 1e9


def _timed(f) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--population", type=int, default=50)
    args = ap.parse_args()
    G, NP = args.generations, args.population
    data = teacher_features(480, 60, np.random.default_rng(0), n_subjects=20)
    X = Standardiser.fit(data["features"])(data["features"])  # all 480 rows are the training set
    y = data["level"].astype(np.float32)
    arch = Architecture(60, (20,), "tanh")
    D = arch.n_weights
    X1T = augment_T(X)
    settings = DESettings(population=NP, generations=G, F=0.5, CR=0.9, init=(0.3, 1.0),
                          bound=5.0, patience=0, loss="l1")
    pop0 = initial_population(arch, settings, np.random.default_rng(1))
    bounds = [(-5.0, 5.0)] * D
    h = arch.hidden[0]
    a0, b0, _, _ = arch.blocks[0]
    a1, b1, _, _ = arch.blocks[1]

    def loss_one(w: np.ndarray) -> float:
        # scipy default: one individual per call, float32, the same arithmetic as the pass.
        w = w.astype(np.float32)
        hid = np.tanh(w[a0:b0].reshape(h, -1) @ X1T)
        out = w[a1:b1 - 1] @ hid
        out += w[b1 - 1]
        return float(np.mean(np.abs(3.0 + 2.0 * out - y)))

    X1T64 = X1T.astype(np.float64)

    def loss_one_f64(w: np.ndarray) -> float:
        # The same objective as plain float64 user code would write it (a second baseline).
        hid = np.tanh(w[a0:b0].reshape(h, -1) @ X1T64)
        return float(np.mean(np.abs(3.0 + 2.0 * (w[a1:b1 - 1] @ hid + w[b1 - 1]) - y)))

    def loss_vec(W: np.ndarray) -> np.ndarray:
        # scipy vectorized: W is (D, S); the float32 population pass of emoreact.
        return population_loss(arch, np.ascontiguousarray(W.T, dtype=np.float32), X1T, y, "l1")

    def mae(w: np.ndarray) -> float:
        return float(np.mean(np.abs(forward(arch, np.asarray(w, np.float32), X) - y)))

    gflops_before = gemm_gflops()
    runs: dict[str, list[dict]] = {"emoreact": [], "scipy_default": [], "scipy_vectorized": [],
                                   "scipy_default_float64": []}
    for rep in range(args.repeats):
        t0 = time.perf_counter()
        res = run_de(arch, X1T, y, settings, np.random.default_rng(2), population=pop0)
        t = time.perf_counter() - t0
        runs["emoreact"].append({"seconds": t, "nfev": res.evaluations, "mae": mae(res.weights),
                                 "generations": res.generations})
        for name, f, kw in (("scipy_default", loss_one, {}),
                            ("scipy_vectorized", loss_vec,
                             {"vectorized": True, "updating": "deferred"}),
                            ("scipy_default_float64", loss_one_f64, {})):
            t0 = time.perf_counter()
            r = differential_evolution(f, bounds, strategy="rand1bin", maxiter=G,
                                       mutation=0.5, recombination=0.9, init=pop0.astype(float),
                                       polish=False, tol=0.0, atol=0.0, seed=2, **kw)
            t = time.perf_counter() - t0
            # vectorized: scipy's nfev counts calls; every call evaluates the whole population.
            nfev = NP * (int(r.nit) + 1) if kw else int(r.nfev)
            runs[name].append({"seconds": t, "nfev": nfev, "mae": mae(r.x),
                               "generations": int(r.nit)})
    # The machine is shared: the best of a measurement before and after the DE runs.
    gflops_peak = max(gflops_before, gemm_gflops())
    n = X.shape[0]
    flop_gen = 2.0 * NP * n * (h * (60 + 1) + (h + 1))  # both layers' multiply-adds per generation
    out: dict = {"bench": "train_de", "network": "60-20-1 tanh", "samples": n, "NP": NP,
                 "generations": G, "F": 0.5, "CR": 0.9, "D": D, "repeats": args.repeats,
                 "numpy": np.__version__, "scipy": scipy.__version__,
                 "blas_threads": os.environ["OPENBLAS_NUM_THREADS"],
                 "np_dot_float32_gflops": round(gflops_peak, 2)}
    for name, rs in runs.items():
        best = min(rs, key=lambda r: r["seconds"])
        gens = max(best["generations"], 1)
        ms = 1e3 * best["seconds"] / gens
        out[name] = {"ms_per_generation": round(ms, 3),
                     "network_evals_per_s": round(best["nfev"] / best["seconds"], 1),
                     "final_train_mae": round(best["mae"], 4), "generations": best["generations"],
                     "seconds_all_repeats": [round(r["seconds"], 3) for r in rs]}
    ours = out["emoreact"]["ms_per_generation"]
    out["emoreact"]["gflops"] = round(flop_gen / (ours * 1e-3) / 1e9, 2)
    out["emoreact"]["fraction_of_np_dot"] = round(out["emoreact"]["gflops"] / gflops_peak, 3)
    out["ratio_vs_scipy_default"] = round(out["scipy_default"]["ms_per_generation"] / ours, 2)
    out["ratio_vs_scipy_vectorized"] = round(out["scipy_vectorized"]["ms_per_generation"] / ours, 2)
    out["ratio_vs_scipy_default_float64"] = round(
        out["scipy_default_float64"]["ms_per_generation"] / ours, 2)
    out["goal"] = {"ms_per_generation<=1.5": ours <= 1.5, "stretch<=1.25": ours <= 1.25,
                   "ratio_default>=3.5": out["ratio_vs_scipy_default"] >= 3.5,
                   "ratio_vectorized>=1.5": out["ratio_vs_scipy_vectorized"] >= 1.5,
                   "fraction>=0.25": out["emoreact"]["fraction_of_np_dot"] >= 0.25}
    text = json.dumps(out, indent=1)
    print(text)
    dest = Path(__file__).resolve().parent / "results"
    dest.mkdir(exist_ok=True)
    (dest / "bench_train.json").write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
