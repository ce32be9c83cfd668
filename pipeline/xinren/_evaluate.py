"""The seed's experiments on the simulator: Algorithm 1 collection, the FK comparison (Tables
II-IV, Fig. 4) and the IK / imitation evaluation (Figs. 5-8, Table V).

Comparators of Table V (simplified, each on the same data and the same sequences):

* Jaeckel et al. [7] — a linear mapping from the face's deformation to the servos, learned from
  the collected samples by least squares (``C = C0 + b + W (S - S0)``, the partial-least-squares
  mapping reduced to ordinary least squares), applied frame by frame and clipped into [0, 255].
* Trovato et al. [13] — a cubic polynomial FK and, per frame, the bounded least-squares inverse
  (Eq. 9, no smoothness term), warm-started at the previous frame.
* Habib et al. [14] — the BP network FK and, per frame, an evolutionary (genetic-style) search of
  the servo box: :func:`scipy.optimize.differential_evolution`, seeded from the run's generator,
  with the previous frame's solution in the initial population.
* Proposed — the energy FK with the smooth IK of Eq. (14) (Algorithm 2).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from scipy import stats
from scipy.optimize import differential_evolution

from ..errors import ConfigError, InputError
from ._fk import FK_KINDS, FKModel, _lstsq, fit_fk
from ._ik import ik_config, imitate, predictor_weights, solve_ik, solve_ik_batch
from ._layout import FACE_H, FACE_W, NOSE_TIP, REGIONS, retarget_68_to_48
from ._metrics import fk_deviations, rmse_c, similarity_metrics
from ._sequences import animator_sequences, performer_sequences
from ._simulator import FaceRobotSimulator, SimulatorParams

__all__ = ["collect_samples", "evaluate_fk", "fit_jaeckel", "run_method", "evaluate_imitation",
           "METHODS", "FK_LABELS"]

FK_LABELS = {"energy": "Our proposed model (energy)", "linear": "Linear model",
             "bp": "BP model [33]", "cubic": "Cubic polynomial model"}
METHODS = ("jaeckel", "trovato", "habib", "proposed")
METHOD_LABELS = {"jaeckel": "Jaeckel method [7] (linear)", "trovato": "Trovato method [13] (cubic)",
                 "habib": "Habib method [14] (NN + genetic)", "proposed": "Our proposed method"}


# -------------------------------------------------------------------------------- collection


def collect_samples(params: SimulatorParams, rng: np.random.Generator, n_samples: int,
                    rest_frames: int = 30, fps: float = 10.0,
                    progress: Callable | None = None) -> dict[str, np.ndarray]:
    """Algorithm 1: random servo vectors, each held for one camera frame, and their shapes.

    Returns
    -------
    dict
        ``servo`` (K, 7) commanded counts, ``effective`` (K, 7), ``shape`` (K, 48, 2) tracked and
        aligned to ``s0``, ``raw`` (K, 48, 2) tracked, ``true`` (K, 48, 2) noise- and head-motion
        free, ``s0`` (48, 2), ``c0`` (7,).
    """
    if n_samples < 1:
        raise ConfigError(f"[xinren] samples must be >= 1, got {n_samples}")
    if fps <= 0:
        raise ConfigError("[xinren] collect_fps must be > 0")
    sim = FaceRobotSimulator(params, rng)
    s0 = sim.estimate_rest_shape(rest_frames, 1.0 / fps)
    sim.reset()
    # line 5 of Algorithm 1: c_j <- 255 x rand, sent as whole counts
    servo = np.floor(rng.random((n_samples, 7)) * 256.0).clip(0, 255)
    chunks = []
    step = 2500
    blocks = range(0, n_samples, step)
    for lo in (progress(blocks, total=len(blocks), desc="collect") if progress else blocks):
        chunks.append(sim.run(servo[lo:lo + step], 1.0 / fps, s0))
    out = {k: np.concatenate([c[k] for c in chunks]) for k in ("effective", "true", "raw", "aligned")}
    return {"servo": servo, "effective": out["effective"], "shape": out["aligned"],
            "raw": out["raw"], "true": out["true"], "s0": s0, "c0": params.rest.copy()}


# ----------------------------------------------------------------------------------- FK study


def fit_jaeckel(c: np.ndarray, s: np.ndarray, s0: np.ndarray) -> np.ndarray:
    """The linear inverse mapping of the Jaeckel comparator: ``W`` (97, 7) with
    ``C = [1, (S - S0)] W`` fitted by least squares on the collected samples."""
    ds = np.asarray(s, dtype=float).reshape(len(s), -1) - np.asarray(s0).reshape(-1)
    return _lstsq(np.c_[np.ones(len(ds)), ds], np.asarray(c, dtype=float))


def evaluate_fk(c: np.ndarray, s: np.ndarray, s0: np.ndarray, c0: np.ndarray,
                rng: np.random.Generator, n_partitions: int = 10, n_train: int = 10000,
                n_test: int = 500, fk_cfg: dict | None = None,
                progress: Callable | None = None) -> dict:
    """Table II-IV and Fig. 4: every FK model on random train/test partitions.

    Returns
    -------
    dict
        ``shape_dev`` (4, R, q), ``position_dev`` (4, R, 48), ``x_dev``/``y_dev`` (4, R, 48) px,
        ``fit_seconds`` (4, R), ``kinds`` (4,), ``partitions`` (R, n_train + n_test) indices,
        and the rows of ``table2``, ``table3``, ``table4`` (lists of dict).
    """
    k = len(c)
    if n_partitions < 2:
        raise ConfigError("[xinren] partitions must be >= 2 (the t-tests need pairs)")
    if n_train < 130 or n_test < 1 or n_train + n_test > k:
        raise ConfigError(f"[xinren] train {n_train} + test {n_test} samples do not fit in the "
                          f"{k} collected samples (train must be >= 130)")
    kinds = list(FK_KINDS)
    m, r = len(kinds), n_partitions
    shape_dev = np.zeros((m, r, n_test))
    pos_dev = np.zeros((m, r, 48))
    x_dev = np.zeros((m, r, 48))
    y_dev = np.zeros((m, r, 48))
    secs = np.zeros((m, r))
    parts = np.zeros((r, n_train + n_test), dtype=np.int64)
    loop = range(r)
    for p in (progress(loop, total=r, desc="fk partitions") if progress else loop):
        perm = rng.permutation(k)[: n_train + n_test]
        parts[p] = perm
        tr, te = perm[:n_train], perm[n_train:]
        for i, kind in enumerate(kinds):
            t0 = time.perf_counter()
            model = fit_fk(kind, c[tr], s[tr], s0, c0, rng=rng, cfg=fk_cfg)
            secs[i, p] = time.perf_counter() - t0
            dev = fk_deviations(s[te], model.predict(c[te]))
            shape_dev[i, p], pos_dev[i, p] = dev["shape"], dev["position"]
            x_dev[i, p], y_dev[i, p] = dev["x"], dev["y"]
    res = {"kinds": np.array(kinds), "shape_dev": shape_dev, "position_dev": pos_dev,
           "x_dev": x_dev, "y_dev": y_dev, "fit_seconds": secs, "partitions": parts}
    res.update(fk_tables(res))
    return res


def fk_tables(res: dict) -> dict:
    """Rows of Tables II, III, IV from :func:`evaluate_fk`'s arrays."""
    kinds = list(res["kinds"])
    shape, pos = res["shape_dev"], res["position_dev"]
    table2 = []
    for i, kind in enumerate(kinds):
        table2.append({"model": FK_LABELS[kind], "kind": kind,
                       "shape_mean": float(shape[i].mean()), "shape_std": float(shape[i].std()),
                       "position_mean": float(pos[i].mean()), "position_std": float(pos[i].std()),
                       "fit_seconds": float(res["fit_seconds"][i].mean())})
    e = kinds.index("energy")
    others = [i for i in range(len(kinds)) if i != e]
    table3 = []
    for i in others:
        for index, arr in (("Shape deviation", shape), ("Position deviation", pos)):
            a = arr[i].mean(axis=1)  # per-partition means of the comparator
            b = arr[e].mean(axis=1)  # and of the energy model (paired by partition)
            t = stats.ttest_rel(a, b)
            ci = t.confidence_interval(0.95)
            p = float(t.pvalue) if np.isfinite(t.pvalue) else 1.0
            table3.append({"method": FK_LABELS[kinds[i]], "kind": kinds[i], "deviation": index,
                           "mean_difference": float(np.mean(a - b)), "t": float(t.statistic),
                           "p_value": p, "adjusted_p": min(1.0, p * len(others)),
                           "ci_low": float(ci.low), "ci_high": float(ci.high)})
    table4 = []
    for kind_i, kind in enumerate(kinds):
        xr = res["x_dev"][kind_i].mean(axis=0) / FACE_W * 100.0
        yr = res["y_dev"][kind_i].mean(axis=0) / FACE_H * 100.0
        for name, idx in REGIONS.items():
            idx = list(idx)
            table4.append({"kind": kind, "region": name,
                           "points": _point_list(idx), "n_points": len(idx),
                           "horizontal_mean": float(xr[idx].mean()),
                           "horizontal_std": float(xr[idx].std()),
                           "vertical_mean": float(yr[idx].mean()),
                           "vertical_std": float(yr[idx].std())})
    return {"table2": table2, "table3": table3, "table4": table4}


def _point_list(idx: list[int]) -> str:
    one = sorted(i + 1 for i in idx)
    runs, start, prev = [], one[0], one[0]
    for v in one[1:] + [None]:
        if v is not None and v == prev + 1:
            prev = v
            continue
        runs.append(f"{start}" if start == prev else f"{start}-{prev}")
        if v is not None:
            start = prev = v
    return ", ".join(runs)


# ----------------------------------------------------------------------------- IK / imitation


def _habib_frame(fk: FKModel, target: np.ndarray, x0: np.ndarray, rng: np.random.Generator,
                 cfg: dict) -> np.ndarray:
    tgt = target.reshape(-1)

    def cost(x: np.ndarray) -> np.ndarray:  # vectorised: x is (7, S)
        r = fk.predict_flat(np.atleast_2d(x.T)) - tgt
        return np.sum(r * r, axis=1)

    pop = int(cfg.get("habib_popsize", 6)) * 7
    init = np.clip(x0 + rng.normal(0, 25.0, (pop, 7)), 0, 255)
    init[0] = np.clip(x0, 0, 255)
    res = differential_evolution(cost, [(0.0, 255.0)] * 7, init=init, vectorized=True,
                                 maxiter=int(cfg.get("habib_generations", 25)), polish=False,
                                 rng=rng, tol=1e-8, updating="deferred")
    return np.clip(res.x, 0, 255)


def run_method(method: str, models: dict, targets48: np.ndarray, ik_cfg: dict,
               rng: np.random.Generator, cfg: dict | None = None) -> np.ndarray:
    """Servo sequence (T, 7) for one performer series by one of :data:`METHODS`."""
    cfg = dict(cfg or {})
    s0 = models["energy"].s0
    if method == "proposed":
        return imitate(models["energy"], targets48, ik_cfg)
    if method == "jaeckel":
        ds = targets48.reshape(len(targets48), -1) - s0.reshape(-1)
        return np.clip(np.c_[np.ones(len(ds)), ds] @ models["jaeckel"], 0, 255)
    out = np.empty((len(targets48), 7))
    prev = models["energy"].c0.copy()
    one = ik_config({**ik_cfg, "solver": "lbfgsb"})
    for t in range(len(targets48)):
        if method == "trovato":
            c, _ = solve_ik(models["cubic"], targets48[t], None, 1.0, prev, one)
        elif method == "habib":
            c = _habib_frame(models["bp"], targets48[t], prev, rng, cfg)
        else:
            raise ConfigError(f"unknown method {method!r} (known: {', '.join(METHODS)})")
        out[t] = prev = c
    return out


def _t1_solve(method: str, models: dict, targets: np.ndarray, phis: np.ndarray, g: float,
              ik_cfg: dict, rng: np.random.Generator, cfg: dict) -> np.ndarray:
    s0 = models["energy"].s0
    if method == "proposed":
        return solve_ik_batch(models["energy"], targets, phis, g, phis, ik_cfg)
    if method == "jaeckel":
        ds = targets.reshape(len(targets), -1) - s0.reshape(-1)
        return np.clip(np.c_[np.ones(len(ds)), ds] @ models["jaeckel"], 0, 255)
    if method == "trovato":
        one = ik_config({**ik_cfg, "solver": "lbfgsb"})
        return solve_ik_batch(models["cubic"], targets, None, 1.0, phis, one)
    return np.array([_habib_frame(models["bp"], targets[i], phis[i], rng, cfg)
                     for i in range(len(targets))])


def evaluate_imitation(models: dict, params: SimulatorParams, rng: np.random.Generator,
                       cfg: dict, progress: Callable | None = None,
                       performer: list[dict] | None = None) -> dict:
    """Figs. 5-8 and Table V on the simulator.

    Parameters
    ----------
    models : dict
        ``energy``, ``cubic``, ``bp`` :class:`FKModel` and ``jaeckel`` (97, 7) inverse map.
    params : SimulatorParams
    rng : numpy.random.Generator
    cfg : dict
        The ``[xinren]`` section (``g``, ``window``, ``poly_degree``, ``g_sweep``, ``test_moments``,
        ``performer_series``, ``animator_per_category``, ``imitate_fps``, ``b_s``, ``b_t``,
        ``t_d``, ``paper_solver_moments``...).
    performer : list of dict, optional
        Performer series (``landmarks68``, ``neutral68``, ``category``) to use instead of the
        generated ones (e.g. from features.h5).

    Returns
    -------
    dict of arrays and table rows (see the CLI for the artefact layout).
    """
    ik_cfg = ik_config(cfg)
    d = ik_cfg["window"]
    fps = float(cfg.get("imitate_fps", 30.0))
    sim = FaceRobotSimulator(params, rng)
    s0 = models["energy"].s0
    say = progress or (lambda it, **kw: it)

    # --- animator sequences and the test set T1 (Fig. 5, 6, 8)
    anim = animator_sequences(params.rest, rng, int(cfg.get("animator_per_category", 5)), fps)
    for a in anim:
        sim.reset()
        a["shape"] = sim.run(a["servos"], 1.0 / fps, s0)["aligned"]
    cand = [(i, t) for i, a in enumerate(anim) for t in range(d, len(a["servos"]))]
    m = int(cfg.get("test_moments", 500))
    if not 1 <= m <= len(cand):
        raise ConfigError(f"[xinren] test_moments must be in 1..{len(cand)}, got {m}")
    pick = rng.choice(len(cand), m, replace=False)
    tg = np.array([anim[cand[p][0]]["shape"][cand[p][1]] for p in pick])
    ct = np.array([anim[cand[p][0]]["servos"][cand[p][1]] for p in pick])
    hist = np.array([anim[cand[p][0]]["servos"][cand[p][1] - d:cand[p][1]][::-1] for p in pick])
    w = predictor_weights(d, ik_cfg["poly_degree"])
    phis = np.clip(np.einsum("k,nkj->nj", w, hist), 0, 255)
    sweep = [float(g) for g in cfg.get("g_sweep", [0.0, 0.2, 0.4, 0.6, 0.8, 1.0])]
    t1_sweep = np.zeros((len(sweep), 7))
    for gi, g in enumerate(say(sweep, total=len(sweep), desc="T1 g sweep")):
        t1_sweep[gi] = rmse_c(solve_ik_batch(models["energy"], tg, phis, g, phis, ik_cfg), ct)
    t1_methods = np.zeros((len(METHODS), 7))
    for mi, method in enumerate(METHODS):
        t1_methods[mi] = rmse_c(_t1_solve(method, models, tg, phis, ik_cfg["g"], ik_cfg, rng, cfg),
                                ct)
    n_paper = min(int(cfg.get("paper_solver_moments", 100)), m)
    pen = ik_config({**ik_cfg, "solver": "penalty"})
    t0 = time.perf_counter()
    pen_out = solve_ik_batch(models["energy"], tg[:n_paper], phis[:n_paper], ik_cfg["g"],
                             phis[:n_paper], pen)
    pen_secs = time.perf_counter() - t0
    lb = ik_config({**ik_cfg, "solver": "lbfgsb"})
    t0 = time.perf_counter()
    lb_out = solve_ik_batch(models["energy"], tg[:n_paper], phis[:n_paper], ik_cfg["g"],
                            phis[:n_paper], lb)
    lb_secs = time.perf_counter() - t0
    solver_rows = [
        {"solver": "penalty (Eq. 15-17, gradient descent)", "moments": n_paper,
         "rmse_c_mean_pct": float(100 * rmse_c(pen_out, ct[:n_paper]).mean()),
         "frames_per_s": n_paper / max(pen_secs, 1e-9)},
        {"solver": "L-BFGS-B (analytic gradient)", "moments": n_paper,
         "rmse_c_mean_pct": float(100 * rmse_c(lb_out, ct[:n_paper]).mean()),
         "frames_per_s": n_paper / max(lb_secs, 1e-9)},
        {"solver": "max |difference| between the two (counts)", "moments": n_paper,
         "rmse_c_mean_pct": float(np.abs(pen_out - lb_out).max()), "frames_per_s": float("nan")},
    ]

    # --- performer series (Fig. 7, Table V)
    if performer is None:
        performer = performer_sequences(rng, int(cfg.get("performer_series", 20)), fps,
                                        float(cfg.get("performer_jitter", 0.01)),
                                        float(cfg.get("performer_head_roll_deg", 1.0)),
                                        int(cfg.get("performer_subject", 0)))
    targets = []
    for p in performer:
        targets.append(retarget_68_to_48(p["landmarks68"], p["neutral68"], robot_neutral=s0))
    b = (float(cfg.get("b_s", 0.3)), float(cfg.get("b_t", 0.5)), float(cfg.get("t_d", 10.0)))

    def indicators(servos_list: list[np.ndarray]) -> np.ndarray:
        vals = []
        for tgt, sv in zip(targets, servos_list):
            sim.reset()
            robot = sim.run(sv, 1.0 / fps, s0)["aligned"]
            r = similarity_metrics(tgt, robot, sv, *b)
            vals.append([r["G_S"], r["G_T"], r["G_D"]])
        return np.array(vals)

    sweep_ind = np.zeros((len(sweep), len(targets), 3))
    sweep_servo_sd = np.zeros((len(sweep), 7))
    for gi, g in enumerate(say(sweep, total=len(sweep), desc="performer g sweep")):
        outs = [imitate(models["energy"], t, {**ik_cfg, "g": g}) for t in targets]
        sweep_ind[gi] = indicators(outs)
        sweep_servo_sd[gi] = np.mean([np.abs(np.diff(o, axis=0)).mean(axis=0) for o in outs],
                                     axis=0)
    method_ind = np.zeros((len(METHODS), len(targets), 3))
    method_servos = {}
    method_secs = np.zeros(len(METHODS))
    for mi, method in enumerate(say(METHODS, total=len(METHODS), desc="Table V methods")):
        t0 = time.perf_counter()
        outs = [run_method(method, models, t, ik_cfg, rng, cfg) for t in targets]
        method_secs[mi] = time.perf_counter() - t0
        method_servos[method] = outs
        method_ind[mi] = indicators(outs)
    n_frames = sum(len(t) for t in targets)
    table5 = [{"method": METHOD_LABELS[mm], "key": mm,
               "space_similarity": float(method_ind[i, :, 0].mean()),
               "time_similarity": float(method_ind[i, :, 1].mean()),
               "movement_smoothness": float(method_ind[i, :, 2].mean()),
               "frames_per_s": n_frames / max(method_secs[i], 1e-9)}
              for i, mm in enumerate(METHODS)]
    lengths = np.array([len(t) for t in targets])
    return {
        "g_sweep": np.array(sweep), "t1_rmse_c_sweep": t1_sweep, "t1_rmse_c_methods": t1_methods,
        "t1_servo_true": ct, "t1_targets": tg, "t1_phi": phis,
        "performer_indicators_sweep": sweep_ind, "performer_servo_speed_sweep": sweep_servo_sd,
        "performer_indicators_methods": method_ind, "performer_lengths": lengths,
        "performer_categories": np.array([p["category"] for p in performer]),
        "performer_targets": np.concatenate(targets),
        "performer_servos_proposed": np.concatenate(method_servos["proposed"]),
        "methods": np.array(METHODS), "table5": table5, "solver_rows": solver_rows,
        "animator_categories": np.array([a["category"] for a in anim]),
    }
