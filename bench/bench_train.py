"""Speed of emoreact's DE (seed 000 Equ. 15) against scipy.optimize.differential_evolution.

Same network (60-20-1 tanh), same 480 training samples (the documented random teacher of
``pipeline/emotion/_synthetic.py``), same initial population, NP = 50, F = 0.5, CR = 0.9,
rand1bin, box ±5, same number of generations, ``polish=False``, ``tol=0``; scipy with its default
per-individual evaluation (updating="immediate") and with ``vectorized=True`` (deferred updating,
the same float32 population pass emoreact uses). Single-threaded BLAS. Also a plain large float32
``np.dot`` in the same run, to state the fraction of the machine's single-core GEMM throughput a
DE generation reaches. Prints JSON (and writes bench/results/bench_train.json).

The peers get the best float32 objective we could write: scipy default calls a per-individual
objective that casts into a reused float32 vector and runs both layers into reused buffers (no
temporaries); scipy vectorized calls emoreact's own population pass with its own reused work
arrays. The machine is shared, so every repeat runs all methods back to back in a rotating order,
and the headline numbers are medians over repeats (wall clock, as the issue asks); the JSON also
gives the per-repeat minimum, the process CPU time (less sensitive to other users of the core)
and the median of the per-repeat (paired) ratios.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_train.py [--generations 200] [--repeats 5]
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
    PassBuffers,
    Standardiser,
    augment_T,
    forward,
    initial_population,
    population_loss,
    TrainSettings,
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
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--population", type=int, default=50)
    args = ap.parse_args()
    G, NP = args.generations, args.population
    data = teacher_features(480, 60, np.random.default_rng(0), n_subjects=20)
    X = Standardiser.fit(data["features"])(data["features"])  # all 480 rows are the training set
    y = data["level"].astype(np.float32)
    arch = Architecture(60, (20,), "tanh")
    D = arch.n_weights
    X1T = augment_T(X)
    # the [train] settings run_de reads in `emoreact train`, with these DE keys
    settings = TrainSettings(de_population=NP, de_generations=G, de_F=0.5, de_CR=0.9,
                             de_init=(0.3, 1.0), de_bound=5.0, de_patience=0, de_loss="l1").de
    pop0 = initial_population(arch, settings, np.random.default_rng(1))
    bounds = [(-settings.bound, settings.bound)] * D
    h = arch.hidden[0]
    a0, b0, _, _ = arch.blocks[0]
    a1, b1, _, _ = arch.blocks[1]

    n = X.shape[0]
    w32 = np.empty(D, dtype=np.float32)
    hid_buf = np.empty((h, n), dtype=np.float32)
    out_buf = np.empty(n, dtype=np.float32)

    def loss_one(w: np.ndarray) -> float:
        # scipy default: one individual per call, float32, the same arithmetic as the pass, into
        # reused buffers (22 us a call here against 27 us for the naive version with temporaries).
        w32[...] = w
        np.matmul(w32[a0:b0].reshape(h, -1), X1T, out=hid_buf)
        np.tanh(hid_buf, out=hid_buf)
        np.matmul(w32[a1:b1 - 1], hid_buf, out=out_buf)
        np.add(out_buf, w32[b1 - 1], out=out_buf)
        np.multiply(out_buf, 2.0, out=out_buf)
        np.add(out_buf, 3.0, out=out_buf)
        np.subtract(out_buf, y, out=out_buf)
        return float(np.abs(out_buf, out=out_buf).sum()) / n

    X1T64 = X1T.astype(np.float64)

    def loss_one_f64(w: np.ndarray) -> float:
        # The same objective as plain float64 user code would write it (a second baseline).
        hid = np.tanh(w[a0:b0].reshape(h, -1) @ X1T64)
        return float(np.mean(np.abs(3.0 + 2.0 * (w[a1:b1 - 1] @ hid + w[b1 - 1]) - y)))

    vec_buffers = PassBuffers()

    def loss_vec(W: np.ndarray) -> np.ndarray:
        # scipy vectorized: W is (D, S); the float32 population pass of emoreact, with its own
        # work arrays reused across calls as run_de does.
        return population_loss(arch, np.ascontiguousarray(W.T, dtype=np.float32), X1T, y, "l1",
                               buffers=vec_buffers)

    def mae(w: np.ndarray) -> float:
        return float(np.mean(np.abs(forward(arch, np.asarray(w, np.float32), X) - y)))

    def run_emoreact() -> dict:
        res = run_de(arch, X1T, y, settings, np.random.default_rng(2), population=pop0)
        return {"nfev": res.evaluations, "w": res.weights, "generations": res.generations}

    def run_scipy(f, **kw):
        def go() -> dict:
            r = differential_evolution(f, bounds, strategy="rand1bin", maxiter=G,
                                       mutation=settings.F, recombination=settings.CR,
                                       init=pop0.astype(float),
                                       polish=False, tol=0.0, atol=0.0, seed=2, **kw)
            # vectorized: scipy's nfev counts calls; every call evaluates the whole population.
            nfev = NP * (int(r.nit) + 1) if kw else int(r.nfev)
            return {"nfev": nfev, "w": r.x, "generations": int(r.nit)}
        return go

    methods = [("emoreact", run_emoreact),
               ("scipy_default", run_scipy(loss_one)),
               ("scipy_vectorized", run_scipy(loss_vec, vectorized=True, updating="deferred")),
               ("scipy_default_float64", run_scipy(loss_one_f64))]
    gflops_before = gemm_gflops()
    runs: dict[str, list[dict]] = {name: [] for name, _ in methods}
    for rep in range(args.repeats):
        k = rep % len(methods)  # rotate the order: no method always runs after the same one
        for name, go in methods[k:] + methods[:k]:
            c0, t0 = time.process_time(), time.perf_counter()
            info = go()
            t, c = time.perf_counter() - t0, time.process_time() - c0
            runs[name].append({"seconds": t, "cpu_seconds": c, "nfev": info["nfev"],
                               "mae": mae(info["w"]), "generations": info["generations"]})
    # The machine is shared: the best of a measurement before and after the DE runs.
    gflops_peak = max(gflops_before, gemm_gflops())
    flop_gen = 2.0 * NP * n * (h * (60 + 1) + (h + 1))  # both layers' multiply-adds per generation
    out: dict = {"bench": "train_de", "network": "60-20-1 tanh", "samples": n, "NP": NP,
                 "generations": G, "F": 0.5, "CR": 0.9, "D": D, "repeats": args.repeats,
                 "numpy": np.__version__, "scipy": scipy.__version__,
                 "blas_threads": os.environ["OPENBLAS_NUM_THREADS"],
                 "np_dot_float32_gflops": round(gflops_peak, 2),
                 "statistic": "median over repeats (wall clock) unless named otherwise"}
    ms: dict[str, np.ndarray] = {}
    cpu_ms: dict[str, np.ndarray] = {}
    for name, rs in runs.items():
        gens = np.array([max(r["generations"], 1) for r in rs], dtype=float)
        ms[name] = 1e3 * np.array([r["seconds"] for r in rs]) / gens
        cpu_ms[name] = 1e3 * np.array([r["cpu_seconds"] for r in rs]) / gens
        med = float(np.median(ms[name]))
        out[name] = {"ms_per_generation": round(med, 3),
                     "ms_per_generation_min": round(float(ms[name].min()), 3),
                     "cpu_ms_per_generation": round(float(np.median(cpu_ms[name])), 3),
                     "network_evals_per_s": round(rs[0]["nfev"] / (med * 1e-3 * gens[0]), 1),
                     "final_train_mae": round(rs[0]["mae"], 4), "generations": rs[0]["generations"],
                     "seconds_all_repeats": [round(r["seconds"], 3) for r in rs],
                     "cpu_seconds_all_repeats": [round(r["cpu_seconds"], 3) for r in rs]}
    ours = out["emoreact"]["ms_per_generation"]
    out["emoreact"]["gflops"] = round(flop_gen / (ours * 1e-3) / 1e9, 2)
    out["emoreact"]["fraction_of_np_dot"] = round(out["emoreact"]["gflops"] / gflops_peak, 3)
    cpu_gflops = flop_gen / (out["emoreact"]["cpu_ms_per_generation"] * 1e-3) / 1e9
    out["emoreact"]["cpu_fraction_of_np_dot"] = round(cpu_gflops / gflops_peak, 3)
    for peer in ("scipy_default", "scipy_vectorized", "scipy_default_float64"):
        out[f"ratio_vs_{peer}"] = round(out[peer]["ms_per_generation"] / ours, 2)
        out[f"paired_ratio_vs_{peer}"] = round(float(np.median(ms[peer] / ms["emoreact"])), 2)
        out[f"cpu_ratio_vs_{peer}"] = round(float(np.median(cpu_ms[peer]))
                                            / out["emoreact"]["cpu_ms_per_generation"], 2)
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
