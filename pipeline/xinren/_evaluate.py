"""The stage's three runs, the seed's experiments on the simulator: Algorithm 1 collection
(:func:`collect_samples`), the FK comparison of Tables II-IV and Fig. 4 (:func:`fit_fk`) and the
IK / imitation evaluation of Figs. 5-8 and Table V (:func:`evaluate_imitation`). Each takes its
inputs, :class:`XinrenSettings` and a random generator and returns a result that writes itself
(:mod:`._study`).

Comparators of Table V (simplified, each on the same data and the same sequences):

* Jaeckel et al. [7] — a linear mapping from the face's deformation to the servos, learned from
  the collected samples by least squares (``C = C0 + b + W (S - S0)``, the partial-least-squares
  mapping reduced to ordinary least squares), applied frame by frame and clipped into [0, 255].
  The aligned shapes have constant and collinear coordinates (the nose tip is the alignment's
  fixed point), so the fit drops those inputs and cuts the collinear direction
  (:func:`~._regress.least_squares`, ``[xinren] lstsq_rcond``); fitted as plain least squares
  its map had entries of 2.2e12 counts per px.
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

from ..errors import ConfigError
from ..threads import stage_threads
from ._fk import FK_KINDS, FKModel, fit_fk_model
from ._ik import imitate, predictor_weights, solve_ik, solve_ik_batch
from ._layout import FACE_H, FACE_W, REGIONS, retarget_68_to_48
from ._metrics import fk_deviations, rmse_c, similarity_metrics
from ._regress import LeastSquares, least_squares
from ._sequences import animator_sequences, performer_sequences
from ._settings import XinrenSettings
from ._simulator import FaceRobotSimulator, SimulatorAssumptions
from ._study import (FKModelSet, FKStudy, ImitationStudy, PerformerSeries, XinrenSamples,
                     _assumption_attrs)

__all__ = ["collect_samples", "fit_fk", "evaluate_imitation", "fit_jaeckel", "run_method",
           "fk_tables", "METHODS", "FK_LABELS"]

FK_LABELS = {"energy": "Our proposed model (energy)", "linear": "Linear model",
             "bp": "BP model [33]", "cubic": "Cubic polynomial model"}
METHODS = ("jaeckel", "trovato", "habib", "proposed")
#: the fit each method of Table V rests on: the Jaeckel map or the FK model of its IK
METHOD_FITS = {"jaeckel": "jaeckel", "trovato": "cubic", "habib": "bp", "proposed": "energy"}
METHOD_LABELS = {"jaeckel": "Jaeckel method [7] (linear)", "trovato": "Trovato method [13] (cubic)",
                 "habib": "Habib method [14] (NN + genetic)", "proposed": "Our proposed method"}

Progress = Callable[..., object]  # ``progress(iterable, total=, desc=)`` -> iterable, as RunContext


def _say(progress: Progress | None):
    return progress or (lambda it, **kw: it)


# -------------------------------------------------------------------------------- collection


@stage_threads()
def collect_samples(*, settings: XinrenSettings, rng: np.random.Generator,
                    progress: Progress | None = None,
                    assumptions: SimulatorAssumptions | None = None) -> XinrenSamples:
    """Algorithm 1: ``settings.samples`` random servo vectors, each held for one camera frame,
    and the shapes the tracker sees, on the simulator of ``settings.simulator``.

    ``S0`` is the mean of ``rest_frames`` tracked rest frames (:meth:`~FaceRobotSimulator.
    estimate_rest_shape`); line 5 of Algorithm 1 draws ``c_j = 255 x rand``, sent as whole counts.

    Parameters
    ----------
    settings : XinrenSettings
        ``samples``, ``rest_frames``, ``collect_fps`` and ``simulator``.
    rng : numpy.random.Generator
        The servo draws, tracking noise and head motion (stream ``"xinren.collect"``).
    progress : callable, optional
        ``progress(iterable, total=, desc=)`` wrapping the collection blocks.
    assumptions : SimulatorAssumptions, optional
        A structural variant of the simulator (the sensitivity study, :mod:`._sensitivity`);
        default the simulator every stage uses. Carried on to the FK models and imitation.

    Returns
    -------
    XinrenSamples
        ``servo`` (K, 7), ``shape`` (K, 48, 2) aligned to ``s0`` (48, 2), ``c0`` (7,), ...
    """
    t0 = time.perf_counter()
    dt = 1.0 / float(settings.collect_fps)
    n = int(settings.samples)
    sim = FaceRobotSimulator(settings.simulator, rng, assumptions)
    s0 = sim.estimate_rest_shape(int(settings.rest_frames), dt)
    sim.reset()
    # line 5 of Algorithm 1: c_j <- 255 x rand, sent as whole counts
    servo = np.floor(rng.random((n, 7)) * 256.0).clip(0, 255)
    chunks = []
    step = 2500
    blocks = range(0, n, step)
    for lo in _say(progress)(blocks, total=len(blocks), desc="collect"):
        chunks.append(sim.run(servo[lo:lo + step], dt, s0))
    out = {k: np.concatenate([c[k] for c in chunks]) for k in ("effective", "true", "raw", "aligned")}
    f32 = lambda a: a.astype(np.float32)  # noqa: E731  (as the artefact stores them)
    return XinrenSamples(servo=f32(servo), shape=f32(out["aligned"]), s0=s0, c0=sim.rest,
                         effective=f32(out["effective"]), raw=f32(out["raw"]),
                         true=f32(out["true"]), simulator=settings.simulator,
                         assumptions=sim.assumptions, collect_fps=float(settings.collect_fps), settings=settings,
                         seconds=time.perf_counter() - t0)


# ----------------------------------------------------------------------------------- FK study


def fit_jaeckel(c: np.ndarray, s: np.ndarray, s0: np.ndarray, *,
                settings: XinrenSettings | None = None) -> LeastSquares:
    """The linear inverse mapping of the Jaeckel comparator, fitted by least squares on the
    collected samples with constant inputs dropped and collinear directions cut.

    Parameters
    ----------
    c : ndarray, shape (K, 7)
        Servo commands (counts).
    s : ndarray, shape (K, 48, 2)
        Aligned shapes (px).
    s0 : ndarray, shape (48, 2)
    settings : XinrenSettings, optional
        ``lstsq_rcond`` (default the ``[xinren]`` default).

    Returns
    -------
    LeastSquares
        ``coef`` is ``W`` (97, 7) counts (per px) with ``C = [1, (S - S0)] W``; row ``1 + 2i
        + a`` belongs to coordinate ``a`` of feature point ``i`` (the nose tip's rows are 0).
    """
    st = XinrenSettings() if settings is None else settings
    ds = np.asarray(s, dtype=float).reshape(len(s), -1) - np.asarray(s0).reshape(-1)
    return least_squares(np.c_[np.ones(len(ds)), ds], np.asarray(c, dtype=float),
                         rcond=float(st.lstsq_rcond), intercept=0)


def _partitions(c: np.ndarray, s: np.ndarray, s0: np.ndarray, c0: np.ndarray,
                rng: np.random.Generator, st: XinrenSettings,
                progress: Progress | None) -> dict[str, np.ndarray]:
    """Every FK model on ``partitions`` random train/test partitions (Tables II-IV, Fig. 4)."""
    k = len(c)
    n_partitions, n_train, n_test = int(st.partitions), int(st.n_train), int(st.n_test)
    if n_train + n_test > k:
        raise ConfigError(f"[xinren] train {n_train} + test {n_test} samples do not fit in the "
                          f"{k} collected samples (train must be >= 130)")
    kinds = list(FK_KINDS)
    m, r = len(kinds), n_partitions
    shape_dev = np.zeros((m, r, n_test))
    pos_dev = np.zeros((m, r, 48))
    x_dev = np.zeros((m, r, 48))
    y_dev = np.zeros((m, r, 48))
    secs = np.zeros((m, r))
    cond = np.zeros((m, r))
    parts = np.zeros((r, n_train + n_test), dtype=np.int64)
    for p in _say(progress)(range(r), total=r, desc="fk partitions"):
        perm = rng.permutation(k)[: n_train + n_test]
        parts[p] = perm
        tr, te = perm[:n_train], perm[n_train:]
        for i, kind in enumerate(kinds):
            t0 = time.perf_counter()
            model = fit_fk_model(kind, c[tr], s[tr], s0, c0, rng=rng, settings=st)
            secs[i, p] = time.perf_counter() - t0
            cond[i, p] = model.fit["condition"]
            dev = fk_deviations(s[te], model.predict(c[te]))
            shape_dev[i, p], pos_dev[i, p] = dev["shape"], dev["position"]
            x_dev[i, p], y_dev[i, p] = dev["x"], dev["y"]
    return {"shape_dev": shape_dev, "position_dev": pos_dev, "x_dev": x_dev, "y_dev": y_dev,
            "fit_seconds": secs, "condition": cond, "partitions": parts,
            "kinds": np.array(kinds)}


@stage_threads()
def fit_fk(*, samples: XinrenSamples, settings: XinrenSettings, rng: np.random.Generator,
           progress: Progress | None = None) -> FKStudy:
    """The FK study: every model of :data:`FK_KINDS` on random train/test partitions (Tables
    II-IV, Fig. 4: Eq. 19's deviations, paired t-tests), then each fitted on all samples, and the
    Jaeckel comparator's inverse map.

    Parameters
    ----------
    samples : XinrenSamples
        From :func:`collect_samples` or :meth:`XinrenSamples.read`.
    settings : XinrenSettings
        ``partitions``, ``n_train``, ``n_test`` and the BP network's ``bp_*``.
    rng : numpy.random.Generator
        Partitions and BP initial weights (stream ``"xinren.fit_fk"``).
    progress : callable, optional

    Returns
    -------
    FKStudy

    Raises
    ------
    ConfigError
        ``n_train + n_test`` exceeds the samples.
    """
    t0 = time.perf_counter()
    c, s, s0, c0 = samples.fit_arrays()
    evaluation = _partitions(c, s, s0, c0, rng, settings, progress)
    tables = fk_tables(evaluation)
    models, fit_secs = {}, {}
    for kind in FK_KINDS:
        t1 = time.perf_counter()
        models[kind] = fit_fk_model(kind, c, s, s0, c0, rng=rng, settings=settings)
        fit_secs[kind] = time.perf_counter() - t1
    jaeckel = fit_jaeckel(c, s, s0, settings=settings)
    conditioning = {**{k: m.fit for k, m in models.items()}, "jaeckel": jaeckel.record()}
    fks = FKModelSet(models, jaeckel.coef, samples.simulator, conditioning=conditioning,
                     assumptions=samples.assumptions)
    return FKStudy(models=fks, evaluation=evaluation, **tables, final_fit_seconds=fit_secs,
                   settings=settings, inputs=() if samples.path is None else (samples.path,),
                   seconds=time.perf_counter() - t0)


def fk_tables(res: dict[str, np.ndarray]) -> dict[str, list[dict]]:
    """Rows of Tables II, III, IV from the partition study's arrays (:attr:`FKStudy.evaluation`)."""
    from scipy import stats  # here, not at import: scipy.stats is ~0.3 s of react's start-up

    kinds = list(res["kinds"])
    shape, pos = res["shape_dev"], res["position_dev"]
    table2 = []
    for i, kind in enumerate(kinds):
        row = {"model": FK_LABELS[kind], "kind": kind,
               "shape_mean": float(shape[i].mean()), "shape_std": float(shape[i].std()),
               "position_mean": float(pos[i].mean()), "position_std": float(pos[i].std()),
               "fit_seconds": float(res["fit_seconds"][i].mean())}
        if "condition" in res:  # the largest over the partitions: the worst-posed fit
            row["condition"] = float(res["condition"][i].max())
        table2.append(row)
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
                 st: XinrenSettings) -> np.ndarray:
    tgt = target.reshape(-1)

    def cost(x: np.ndarray) -> np.ndarray:  # vectorised: x is (7, S)
        r = fk.predict_flat(np.atleast_2d(x.T)) - tgt
        return np.sum(r * r, axis=1)

    pop = int(st.habib_popsize) * 7
    init = np.clip(x0 + rng.normal(0, 25.0, (pop, 7)), 0, 255)
    init[0] = np.clip(x0, 0, 255)
    from scipy.optimize import differential_evolution  # not at import: react's start-up

    res = differential_evolution(cost, [(0.0, 255.0)] * 7, init=init, vectorized=True,
                                 maxiter=int(st.habib_generations), polish=False,
                                 rng=rng, tol=1e-8, updating="deferred")
    return np.clip(res.x, 0, 255)


def _jaeckel(fks: FKModelSet, targets48: np.ndarray) -> np.ndarray:
    ds = targets48.reshape(len(targets48), -1) - fks["energy"].s0.reshape(-1)
    return np.clip(np.c_[np.ones(len(ds)), ds] @ fks.jaeckel, 0, 255)


def _fit_condition(models: FKModelSet, method: str) -> dict[str, float]:
    """``{"fit_condition": ...}``: the condition number of the fit ``method`` rests on (empty
    for models from a file written before issue 12)."""
    rec = models.conditioning.get(METHOD_FITS[method])
    return {"fit_condition": float(rec["condition"])} if rec else {}


def run_method(method: str, fks: FKModelSet, targets48: np.ndarray, settings: XinrenSettings,
               rng: np.random.Generator) -> np.ndarray:
    """Servo sequence (T, 7) for one performer series (T, 48, 2) by one of :data:`METHODS`.

    ``proposed`` is Algorithm 2 (:func:`imitate`) with the energy model; the comparators are
    described in the module docstring (``habib`` draws from ``rng``).
    """
    if method == "proposed":
        return imitate(fks["energy"], targets48, settings)
    if method == "jaeckel":
        return _jaeckel(fks, targets48)
    if method not in METHODS:
        raise ConfigError(f"unknown method {method!r} (known: {', '.join(METHODS)})")
    out = np.empty((len(targets48), 7))
    prev = fks["energy"].c0.copy()
    one = settings.replace(solver="lbfgsb")
    for t in range(len(targets48)):
        if method == "trovato":
            c, _ = solve_ik(fks["cubic"], targets48[t], None, 1.0, prev, one)
        else:
            c = _habib_frame(fks["bp"], targets48[t], prev, rng, settings)
        out[t] = prev = c
    return out


def _t1_solve(method: str, fks: FKModelSet, targets: np.ndarray, phis: np.ndarray, g: float,
              st: XinrenSettings, rng: np.random.Generator) -> np.ndarray:
    if method == "proposed":
        return solve_ik_batch(fks["energy"], targets, phis, g, phis, st)
    if method == "jaeckel":
        return _jaeckel(fks, targets)
    if method == "trovato":
        return solve_ik_batch(fks["cubic"], targets, None, 1.0, phis, st.replace(solver="lbfgsb"))
    return np.array([_habib_frame(fks["bp"], targets[i], phis[i], rng, st)
                     for i in range(len(targets))])


@stage_threads()
def evaluate_imitation(*, models: FKModelSet, settings: XinrenSettings,
                       rng: np.random.Generator, performer: PerformerSeries | None = None,
                       progress: Progress | None = None,
                       expression_scale: float = 1.0) -> ImitationStudy:
    """The imitation study on the simulator: Figs. 5-8 and Table V.

    The animators' servo sequences are played on the simulator; ``test_moments`` random moments
    of them (after the first ``window`` frames) form the test set T1, solved from the trajectory
    predictor's ``Phi*`` (Eq. 11-13) for every ``g`` of ``g_sweep`` (Fig. 6) and by the four
    methods (Figs. 5, 8), and by the paper's penalty solver against L-BFGS-B. The performer
    series are retargeted (:func:`retarget_68_to_48`) and imitated by Algorithm 2 for every
    ``g`` (Fig. 7) and by the four methods (Table V: ``G^S``, ``G^T``, ``G^D``).

    Parameters
    ----------
    models : FKModelSet
        ``energy``, ``cubic``, ``bp`` FK models and the Jaeckel map (:attr:`FKStudy.models` or
        :meth:`FKModelSet.read`); their ``simulator`` (else ``settings.simulator``) plays the
        servos.
    settings : XinrenSettings
        ``g``, ``window``, ``poly_degree``, ``solver`` and its options, ``g_sweep``,
        ``test_moments``, ``performer_*``, ``animator_per_category``, ``imitate_fps``, ``b_s``,
        ``b_t``, ``t_d``, ``paper_solver_moments``, ``habib_*``.
    rng : numpy.random.Generator
        Animator and performer sequences, T1, the simulator's noise, the Habib search (stream
        ``"xinren.imitate"``).
    performer : PerformerSeries, optional
        Series to imitate instead of ``performer_series`` generated ones (e.g.
        :meth:`PerformerSeries.from_features`).
    progress : callable, optional
    expression_scale : float, optional
        The performer's expressions this many times their size on the robot's face: every
        retargeted target becomes ``S0 + k (S*(t) - S0)`` (its landmark noise scales with it);
        > 0, default 1 (the sensitivity study, :mod:`._sensitivity`). The simulator's structural
        assumptions come with ``models`` (:attr:`FKModelSet.assumptions`).

    Returns
    -------
    ImitationStudy

    Raises
    ------
    ConfigError
        ``test_moments`` exceeds the animator moments, or ``expression_scale`` is not > 0.
    """
    t_start = time.perf_counter()
    st = settings
    d = int(st.window)
    g_ik = float(st.g)
    fps = float(st.imitate_fps)
    k_expr = float(expression_scale)
    if not (np.isfinite(k_expr) and k_expr > 0):
        raise ConfigError(f"expression_scale must be a number > 0, got {expression_scale!r}")
    sim = FaceRobotSimulator(models.simulator or st.simulator, rng, models.assumptions)
    energy = models["energy"]
    s0 = energy.s0
    say = _say(progress)

    # --- animator sequences and the test set T1 (Fig. 5, 6, 8)
    anim = animator_sequences(sim.rest, rng, int(st.animator_per_category), fps)
    for a in anim:
        sim.reset()
        a["shape"] = sim.run(a["servos"], 1.0 / fps, s0)["aligned"]
    cand = [(i, t) for i, a in enumerate(anim) for t in range(d, len(a["servos"]))]
    m = int(st.test_moments)
    if not 1 <= m <= len(cand):
        raise ConfigError(f"[xinren] test_moments must be in 1..{len(cand)}, got {m}")
    pick = rng.choice(len(cand), m, replace=False)
    tg = np.array([anim[cand[p][0]]["shape"][cand[p][1]] for p in pick])
    ct = np.array([anim[cand[p][0]]["servos"][cand[p][1]] for p in pick])
    hist = np.array([anim[cand[p][0]]["servos"][cand[p][1] - d:cand[p][1]][::-1] for p in pick])
    w = predictor_weights(d, int(st.poly_degree))
    phis = np.clip(np.einsum("k,nkj->nj", w, hist), 0, 255)
    sweep = [float(g) for g in st.g_sweep]
    t1_sweep = np.zeros((len(sweep), 7))
    for gi, g in enumerate(say(sweep, total=len(sweep), desc="T1 g sweep")):
        t1_sweep[gi] = rmse_c(solve_ik_batch(energy, tg, phis, g, phis, st), ct)
    t1_methods = np.zeros((len(METHODS), 7))
    for mi, method in enumerate(METHODS):
        t1_methods[mi] = rmse_c(_t1_solve(method, models, tg, phis, g_ik, st, rng), ct)
    n_paper = min(int(st.paper_solver_moments), m)
    t0 = time.perf_counter()
    pen_out = solve_ik_batch(energy, tg[:n_paper], phis[:n_paper], g_ik, phis[:n_paper],
                             st.replace(solver="penalty"))
    pen_secs = time.perf_counter() - t0
    lb = st.replace(solver="lbfgsb")
    t0 = time.perf_counter()
    lb_out = solve_ik_batch(energy, tg[:n_paper], phis[:n_paper], g_ik, phis[:n_paper], lb)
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
        series = performer_sequences(rng, int(st.performer_series), fps,
                                     float(st.performer_jitter),
                                     float(st.performer_head_roll_deg),
                                     int(st.performer_subject))
    else:
        series = list(performer.series)
    targets = []
    for p in series:
        tgt = retarget_68_to_48(p["landmarks68"], p["neutral68"], robot_neutral=s0)
        targets.append(tgt if k_expr == 1.0 else s0[None] + k_expr * (tgt - s0[None]))
    b = (float(st.b_s), float(st.b_t), float(st.t_d))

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
        st_g = st.replace(g=g)
        outs = [imitate(energy, t, st_g) for t in targets]
        sweep_ind[gi] = indicators(outs)
        sweep_servo_sd[gi] = np.mean([np.abs(np.diff(o, axis=0)).mean(axis=0) for o in outs],
                                     axis=0)
    method_ind = np.zeros((len(METHODS), len(targets), 3))
    method_servos = {}
    method_secs = np.zeros(len(METHODS))
    for mi, method in enumerate(say(METHODS, total=len(METHODS), desc="Table V methods")):
        t0 = time.perf_counter()
        outs = [run_method(method, models, t, st, rng) for t in targets]
        method_secs[mi] = time.perf_counter() - t0
        method_servos[method] = outs
        method_ind[mi] = indicators(outs)
    n_frames = sum(len(t) for t in targets)
    table5 = [{"method": METHOD_LABELS[mm], "key": mm,
               "space_similarity": float(method_ind[i, :, 0].mean()),
               "time_similarity": float(method_ind[i, :, 1].mean()),
               "movement_smoothness": float(method_ind[i, :, 2].mean()),
               "frames_per_s": n_frames / max(method_secs[i], 1e-9),
               **_fit_condition(models, mm)}
              for i, mm in enumerate(METHODS)]
    lengths = np.array([len(t) for t in targets])
    arrays = {
        "g_sweep": np.array(sweep), "t1_rmse_c_sweep": t1_sweep, "t1_rmse_c_methods": t1_methods,
        "t1_servo_true": ct, "t1_targets": tg, "t1_phi": phis,
        "performer_indicators_sweep": sweep_ind, "performer_servo_speed_sweep": sweep_servo_sd,
        "performer_indicators_methods": method_ind, "performer_lengths": lengths,
        "performer_categories": np.array([p["category"] for p in series]),
        "performer_targets": np.concatenate(targets),
        "performer_servos_proposed": np.concatenate(method_servos["proposed"]),
        "methods": np.array(METHODS),
        "animator_categories": np.array([a["category"] for a in anim]),
    }
    sources = (models.path, None if performer is None else performer.path)
    inputs = tuple(p for p in sources if p is not None)
    return ImitationStudy(arrays=arrays, table5=table5, solver_rows=solver_rows, settings=st,
                          inputs=inputs, seconds=time.perf_counter() - t_start,
                          conditioning=models.conditioning,
                          variant={**_assumption_attrs(models.assumptions),
                                   **({"expression_scale": k_expr} if k_expr != 1.0 else {})})
