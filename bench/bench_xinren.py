"""XIN-REN speed: FK fit on 10,000 samples and IK frames/s for both solvers (JSON on stdout).

Peers measured in the same run: the explicit-inverse form of Eq. (7), ``Y^T X (X^T X)^-1``
(numpy.linalg.inv), against the lstsq solve the stage uses; and the paper's penalty/gradient-descent
IK against the default bounded Gauss-Newton and L-BFGS-B. Frames/s are given per wall second and
per CPU second of this process (the machine is shared, so wall time is noisy).
"""

from __future__ import annotations

import json
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from emoreact.pipeline.xinren import (XinrenSettings, collect_samples,  # noqa: E402
                                      fit_fk_model, imitate, performer_sequences,
                                      retarget_68_to_48)


def _timed(fn, repeat=3):
    best_w, best_c, out = np.inf, np.inf, None
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best_w = min(best_w, time.perf_counter() - w0)
        best_c = min(best_c, time.process_time() - c0)
    return out, best_w, best_c


def main() -> None:
    smp = collect_samples(settings=XinrenSettings(samples=10500), rng=np.random.default_rng(0))
    c, s, s0, c0 = smp.fit_arrays()
    c, s = c[:10000], s[:10000]
    fk, w_fit, c_fit = _timed(lambda: fit_fk_model("energy", c, s, s0, c0))

    def explicit_inverse():
        x = (c - c0) / 255.0
        xe = x * np.abs(x)
        ds = s.reshape(len(s), -1) - s0.reshape(-1)
        ye = ds * np.abs(ds)
        return ye.T @ xe @ np.linalg.inv(xe.T @ xe)

    a_inv, w_inv, c_inv = _timed(explicit_inverse)
    perf = performer_sequences(np.random.default_rng(1), 6)
    targets = [retarget_68_to_48(p["landmarks68"], p["neutral68"], robot_neutral=s0) for p in perf]
    rows = {}
    few = targets[:2]  # the paper's solver is slow: it and its comparison run on two series
    for solver in ("gn", "lbfgsb", "penalty"):
        use = few if solver == "penalty" else targets
        n = sum(len(t) for t in use)
        st = XinrenSettings(solver=solver)
        outs, w, cpu = _timed(lambda: [imitate(fk, t, st) for t in use],
                              repeat=1 if solver == "penalty" else 3)
        rows[solver] = {"frames": n, "wall_s": w, "cpu_s": cpu, "frames_per_s_wall": n / w,
                        "frames_per_s_cpu": n / cpu, "servos": np.concatenate(outs)}
    ref = rows["penalty"]["servos"]
    n_few = len(ref)
    result = {
        "fk_fit_10000": {"lstsq_s_wall": w_fit, "lstsq_s_cpu": c_fit,
                         "explicit_inverse_s_wall": w_inv,
                         "max_abs_diff_A": float(np.abs(a_inv - fk.params["A"]).max()),
                         "ratio_inverse_over_lstsq_cpu": c_inv / max(c_fit, 1e-12)},
        "ik": {k: {kk: vv for kk, vv in v.items() if kk != "servos"}
               | {"max_servo_diff_vs_penalty": float(np.abs(v["servos"][:n_few] - ref).max()),
                  "mean_servo_diff_vs_penalty": float(np.abs(v["servos"][:n_few] - ref).mean())}
               for k, v in rows.items()},
        "ik_speedup_gn_over_penalty_cpu": rows["gn"]["frames_per_s_cpu"]
        / rows["penalty"]["frames_per_s_cpu"],
        "ik_speedup_lbfgsb_over_penalty_cpu": rows["lbfgsb"]["frames_per_s_cpu"]
        / rows["penalty"]["frames_per_s_cpu"],
        "goal_default_solver_1000_fps_cpu": rows["gn"]["frames_per_s_cpu"] >= 1000,
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
