"""Building an AAM from landmarked faces: Procrustes + shape PCA (Equ. 1), Delaunay mesh and
reference frames, warped and normalised textures (Equ. 2), texture PCA (Equ. 3), the combined
appearance model (Equ. 4-7), fitter tables, the box-to-shape initialisation, the regression
cascade, the quality threshold, and the per-scale choice of fitting algorithm by measurement."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
from scipy.linalg import eigh

from ..errors import ConfigError, InputError
from ._algorithms import ALGORITHMS
from ._appearance import feature_extractor
from ._detect import init_shape_from_box, learn_box_template, match_box
from ._fit import (check_mirror, estimated_ms, fit_aam, level_image, prepare_image,
                   shape_diagonal, to_level)
from ._metrics import nme
from ._model import AAM, ScaleModel, normalise_texture
from ._procrustes import align_similarity, apply_similarity, generalised_procrustes, similarity_params
from ._settings import FitAAMSettings
from ._tables import prepare_tables
from ._warp import build_frame, outer_band, sample_texture
from ._workspace import FitWorkspace, LevelWorkspace, cascade_weights, inv2

__all__ = ["build_aam", "init_errors", "perturbed_inits", "pca_rows"]

Progress = Callable[[Iterable], Iterable]


def _identity(it: Iterable) -> Iterable:
    return it


def pca_rows(X: np.ndarray, fraction: float, max_k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PCA of the rows of a centred matrix, on the smaller Gram side, without copying ``X``.

    Parameters
    ----------
    X : ndarray, shape (n, D) float32, rows already mean-centred (not modified)
    fraction : float in (0, 1]
        Keep the fewest modes explaining at least this fraction of the variance.
    max_k : int

    Returns
    -------
    modes : ndarray, shape (D, k) float32, orthonormal columns
    var : ndarray, shape (k,) eigenvalues
    coeffs : ndarray, shape (n, k) float64, ``X @ modes``
    """
    n, D = X.shape
    if n < 2:
        raise InputError("need at least two training faces for PCA")
    if n <= D:
        K = (X @ X.T).astype(np.float64)                         # (n, n) Gram matrix
        w, U = eigh(K)
        w, U = np.maximum(w[::-1], 0.0), U[:, ::-1]
    else:
        C = (X.T @ X).astype(np.float64)                         # (D, D) scatter matrix
        w, V = eigh(C)
        w, V = np.maximum(w[::-1], 0.0), V[:, ::-1]
    total = w.sum()
    if total <= 0:
        raise InputError("training data has no variance (all faces identical?)")
    k = int(np.searchsorted(np.cumsum(w) / total, min(fraction, 1.0) - 1e-12) + 1)
    k = max(1, min(k, max_k, n - 1, D))
    if n <= D:
        modes = (X.T @ (U[:, :k] / np.sqrt(np.maximum(w[:k], 1e-12))).astype(np.float32))
        q, _ = np.linalg.qr(modes.astype(np.float64))
        modes = (q * np.sign(np.sum(q * modes, axis=0))).astype(np.float32)
    else:
        modes = V[:, :k].astype(np.float32)
    coeffs = (X @ modes).astype(np.float64)
    return modes, w[:k] / (n - 1), coeffs


def _choose_k(var: np.ndarray, fraction: float, max_k: int) -> int:
    k = int(np.searchsorted(np.cumsum(var) / var.sum(), min(fraction, 1.0) - 1e-12) + 1)
    return max(1, min(k, max_k, var.size))


def _similarity_basis(s0: np.ndarray) -> np.ndarray:
    c = s0 - s0.mean(0)
    rot = np.stack([-c[:, 1], c[:, 0]], 1)
    tx = np.tile([1.0, 0.0], (s0.shape[0], 1))
    ty = np.tile([0.0, 1.0], (s0.shape[0], 1))
    return np.stack([c.ravel(), rot.ravel(), tx.ravel(), ty.ravel()], 1)


# ------------------------------------------------------------------------- init error model


def init_errors(mean_shape: np.ndarray, inits: np.ndarray, truths: np.ndarray) -> np.ndarray:
    """Initialisation errors as ``(log scale, angle, dx, dy)`` rows, translations in units of the
    true shape's box diagonal: the similarity taking the true shape's placement to the init's."""
    At, tt = align_similarity(np.broadcast_to(mean_shape, truths.shape), truths)
    Ai, ti = align_similarity(np.broadcast_to(mean_shape, inits.shape), inits)
    rel = np.linalg.inv(At) @ Ai
    scale, angle = similarity_params(rel)
    diag = np.array([shape_diagonal(t) for t in truths])
    return np.column_stack([np.log(scale), angle, (ti - tt) / diag[:, None]])


def perturbed_inits(mean_shape: np.ndarray, truths: np.ndarray, errors: np.ndarray,
                    rng: np.random.Generator, jitter: float = 0.3) -> np.ndarray:
    """Initial shapes: the mean shape placed like each truth, then moved by an error drawn from
    ``errors`` (rows of :func:`init_errors`) plus Gaussian jitter of ``jitter`` × their spread."""
    n = truths.shape[0]
    pick = errors[rng.integers(0, errors.shape[0], n)]
    spread = errors.std(axis=0) + np.array([0.01, np.deg2rad(1.0), 0.01, 0.01])
    e = pick + rng.normal(0.0, 1.0, (n, 4)) * spread * jitter
    At, tt = align_similarity(np.broadcast_to(mean_shape, truths.shape), truths)
    sc = np.exp(e[:, 0])
    R = np.stack([np.stack([np.cos(e[:, 1]), -np.sin(e[:, 1])], -1),
                  np.stack([np.sin(e[:, 1]), np.cos(e[:, 1])], -1)], -2) * sc[:, None, None]
    A = At @ R
    diag = np.array([shape_diagonal(t) for t in truths])
    t = tt + e[:, 2:] * diag[:, None]
    return apply_similarity(A, t, np.broadcast_to(mean_shape, truths.shape))


_DEFAULT_ERRORS = np.array([[0.0, 0.0, 0.0, 0.0]])
_DEFAULT_SPREAD = np.array([0.08, np.deg2rad(6.0), 0.05, 0.05])


# ------------------------------------------------------------------------------------- build


def build_aam(images: np.ndarray, landmarks: np.ndarray, settings: FitAAMSettings,
              rng: np.random.Generator, *, val_images: np.ndarray | None = None,
              val_landmarks: np.ndarray | None = None, progress: Progress = _identity,
              log: Callable[[str], None] = lambda m: None) -> AAM:
    """Build a multi-resolution AAM.

    Parameters
    ----------
    images : ndarray, shape (n, H, W) or (n, H, W, 3) uint8
        Training faces (grey or BGR).
    landmarks : ndarray, shape (n, P, 2)
        Their landmarks, pixels, any point count P >= 3.
    settings : FitAAMSettings
        The ``[fit_aam]`` settings (those of :meth:`FitAAMSettings.build_config` are read).
    rng : numpy.random.Generator
        Draws the regression cascade's training perturbations and the selection subset.
    val_images, val_landmarks : optional
        Held-out faces for choosing the fitting algorithm per scale (default: a slice of train).
    progress : callable wrapping an iterable (progress bar)
    log : callable
        Receives one-line progress notes.

    Returns
    -------
    AAM
    """
    if not isinstance(settings, FitAAMSettings):
        raise TypeError(f"build_aam takes FitAAMSettings (FitAAMSettings.from_config(section) for "
                        f"a config dict), got {type(settings).__name__}")
    L = np.asarray(landmarks, dtype=np.float64)
    if L.ndim != 3 or L.shape[2] != 2 or L.shape[1] < 3:
        raise InputError(f"landmarks must be (n, P, 2) with P >= 3, got {L.shape}")
    if not np.all(np.isfinite(L)):
        raise InputError("training landmarks contain NaN")
    n, P = L.shape[:2]
    if settings.mirror_fit:
        check_mirror(P)  # refuses another markup before any work
    channels = 3 if settings.colour else 1
    extractor = feature_extractor(settings.features)
    tex_channels = extractor.channels(channels)
    gradients = any(ALGORITHMS[a].needs_gradients for a in settings.candidates)
    if channels == 3 and np.asarray(images).ndim != 4:
        raise ConfigError("[fit_aam] colour = true needs colour (BGR) images; the data set is grey")
    t_start = time.perf_counter()

    # shape model (Equ. 1)
    aligned, mean = generalised_procrustes(L)
    Xs = (aligned - mean).reshape(n, -1)
    U, sv, Vt = np.linalg.svd(Xs, full_matrices=False)
    svar = sv ** 2 / max(n - 1, 1)
    ks = min(_choose_k(svar, float(settings.shape_variance), int(settings.max_shape_modes)), n - 1)
    shape_modes = Vt[:ks].T.copy()
    shape_var = svar[:ks]
    b_s = Xs @ shape_modes
    from scipy.spatial import Delaunay  # only a build needs it: ~0.1 s off react's start-up

    triangles = Delaunay(mean).simplices.astype(np.int32)
    log(f"shape model: {ks} modes ({shape_var.sum() / svar.sum():.1%} of variance), "
        f"{len(triangles)} triangles")

    # reference frames, one per scale
    diag = float(settings.diagonal)
    vdiag = float(settings.image_diagonal) or diag       # resolution the face is seen at
    scales: list[ScaleModel] = []
    for f in settings.scales:
        frame = build_frame(mean, triangles, diag * f)
        A, _ = align_similarity(mean, frame.shape)
        sigma = float(np.hypot(A[0, 0], A[1, 0]))
        basis, _ = np.linalg.qr(np.concatenate([_similarity_basis(frame.shape), shape_modes], 1))
        scales.append(ScaleModel(factor=float(f), frame=frame, sigma=sigma, basis=basis,
                                 tex_mean=np.zeros(0), tex_modes=np.zeros((0, 0)),
                                 tex_var=np.zeros(0)))

    # textures (Equ. 2), one float32 matrix per scale, filled in place
    texs = [np.empty((n, sm.frame.n_pixels * tex_channels), dtype=np.float32) for sm in scales]
    for i in progress(range(n)):
        img = prepare_image(images[i], channels)
        d = shape_diagonal(L[i])
        for sm, X in zip(scales, texs):
            im, kx, ky = level_image(img, sm.factor * vdiag / d)
            X[i] = normalise_texture(sample_texture(extractor(im), sm.frame,
                                                    to_level(L[i], kx, ky)).ravel())

    # texture PCA (Equ. 3) and combined model (Equ. 4-5) per scale
    for sm, X in zip(scales, texs):
        mean_g = X.mean(axis=0)
        for lo in range(0, n, 4096):
            X[lo:lo + 4096] -= mean_g
        modes, tvar, b_g = pca_rows(X, float(settings.texture_variance), int(settings.max_texture_modes))
        sm.tex_mean, sm.tex_modes, sm.tex_var = mean_g, modes, tvar
        sm.ws = float(np.sqrt(tvar.sum() / shape_var.sum()))
        b = np.concatenate([sm.ws * b_s, b_g], axis=1)
        w, Q = eigh(b.T @ b / max(n - 1, 1))
        w, Q = np.maximum(w[::-1], 0), Q[:, ::-1]
        kc = _choose_k(w, float(settings.appearance_variance), b.shape[1])
        sm.q, sm.c_var = Q[:, :kc].copy(), w[:kc]
        prepare_tables(sm, tex_channels, triangles, gradients=gradients)
        log(f"scale {sm.factor:g}: {sm.frame.n_pixels} px, {modes.shape[1]} texture modes, "
            f"{kc} appearance modes")
    del texs

    model = AAM(mean_shape=mean, shape_modes=shape_modes, shape_var=shape_var,
                triangles=triangles, diagonal=diag, channels=channels, scales=scales,
                box_template=np.zeros((P, 2)), meta={"shape_clip": float(settings.shape_clip),
                                                       "tolerance": float(settings.tolerance),
                                                       "n_train": int(n)},
                features=extractor.name, image_diagonal=float(settings.image_diagonal))
    detector = settings.detector
    # the box template (and the init errors the cascade trains on) from the default cascade's
    # boxes alone: a fallback cascade only answers where it finds none, with boxes of its shape
    primary = detector.primary
    model.meta["detector"] = detector.as_dict()

    # box-to-shape similarity from Haar detections on (up to box_max_faces) training faces
    sub = rng.permutation(n)[: int(settings.box_max_faces)]
    boxes, idx = [], []
    for i in progress(sub):
        found = primary(np.asarray(images[i]))
        j = match_box(found, L[i])
        if j >= 0:
            boxes.append(found[j])
            idx.append(i)
    idx = np.asarray(idx, dtype=int)
    if len(idx) >= 5:
        model.box_template = learn_box_template(mean, np.asarray(boxes), L[idx])
        inits = np.stack([init_shape_from_box(model, b) for b in boxes])
        errors = init_errors(mean, inits, L[idx])
        model.meta["box_detected"] = [int(len(idx)), int(len(sub))]
    else:
        # no usable detections: a box 1.15 × the shape's extent, centred; the init error model is
        # then a generic Gaussian (recorded so a user can see it)
        lo, hi = L.min(axis=1), L.max(axis=1)
        side = (hi - lo).max(axis=1) * 1.15
        bx = np.column_stack([(lo + hi) / 2 - side[:, None] / 2, side, side])
        model.box_template = learn_box_template(mean, bx, L)
        errors = _DEFAULT_ERRORS
        model.meta["box_detected"] = [int(len(idx)), int(len(sub))]
        log(f"only {len(idx)} of {len(sub)} training faces detected: box template from landmarks")
    spread = errors.std(axis=0) if len(errors) > 1 else _DEFAULT_SPREAD
    model.meta["init_error_std"] = [float(v) for v in spread]
    if len(errors) < 20:
        errors = np.random.default_rng(0).normal(0, 1, (200, 4)) * _DEFAULT_SPREAD + errors.mean(0)
    model.meta["init_errors"] = errors.tolist() if len(errors) <= 4000 else errors[:4000].tolist()

    # the workspace of the model so far (no cascade yet) for the threshold and the cascade's
    # training; the plan selection's fits use the complete model's own (model.workspace)
    levels = FitWorkspace(model).levels
    # quality threshold: texture residual at the true shapes of held-out faces (validation split
    # when given: training faces are explained better than unseen ones and would set it too low)
    held = val_landmarks is not None and len(val_landmarks) >= 10
    src_img, src_l = (val_images, np.asarray(val_landmarks, np.float64)) if held else (images, L)
    res = []
    for i in rng.permutation(len(src_l))[:500]:
        img = prepare_image(src_img[i], channels)
        im, kx, ky = level_image(img, vdiag / shape_diagonal(src_l[i]))
        fine = levels[-1]
        res.append(fine.residual(fine.sample(extractor(im), to_level(src_l[i], kx, ky))))
    model.residual_threshold = float(np.quantile(res, float(settings.residual_quantile))
                                     * float(settings.residual_margin))
    model.meta["residual_at_truth_median"] = float(np.median(res))
    model.meta["residual_calibration"] = "validation" if held else "training"

    # regression cascade
    if any(ALGORITHMS[a].needs_cascade for a in settings.candidates):
        _train_sdm(model, levels, images, L, errors, settings, rng, progress, log)

    # choose the algorithm per scale by measurement
    _select_plan(model, images, L, val_images, val_landmarks, errors, settings, rng, log)
    # the plan is chosen for single fits; a mirrored pair is two of them, averaged
    if settings.mirror_fit:
        model.meta["mirror_fit"] = True
    if settings.retry_shifts:
        model.meta["retry_shifts"] = [float(v) for v in settings.retry_shifts]
    model.meta["build_seconds"] = float(time.perf_counter() - t_start)
    return model


def _train_sdm(model: AAM, levels: tuple[LevelWorkspace, ...], images, L, errors,
               settings: FitAAMSettings, rng, progress, log) -> None:
    """Train the cascade of linear regressors (Cootes' ``δp = R δg``, in stages) level by level
    on perturbed initialisations drawn from the measured box-initialisation errors; samples
    carry their shapes from one stage and level to the next, as the fitter will."""
    n, P = L.shape[:2]
    per = max(1, min(int(settings.sdm_perturbations), int(settings.sdm_max_samples) // n))
    face = np.repeat(np.arange(n), per)
    truth = L[face]
    # half the samples start like the measured Haar initialisations, half from a broader
    # Gaussian (sdm_spread) so that the cascade also recovers from worse starts (tracking, other
    # detectors, perturbed-truth benchmarks)
    cur = perturbed_inits(model.mean_shape, truth, errors, rng)
    broad = rng.random(face.size) < float(settings.sdm_broad_fraction)
    if broad.any():
        sc, rot, sh = (float(v) for v in settings.sdm_spread)
        e = np.column_stack([rng.normal(0, sc, broad.sum()), rng.normal(0, np.deg2rad(rot), broad.sum()),
                             rng.normal(0, sh, (broad.sum(), 2))])
        cur[broad] = perturbed_inits(model.mean_shape, truth[broad], e, rng, jitter=0.0)
    d0 = np.array([shape_diagonal(s) for s in cur])
    clip = float(settings.shape_clip)
    ridge = float(settings.sdm_ridge)
    stages = int(settings.sdm_stages)
    channels = model.tex_channels
    extractor = model.extractor
    for lv, sm in zip(levels, model.scales):
        npx = sm.frame.n_pixels
        keep = np.sort(np.random.default_rng(1234).permutation(npx)[: int(settings.sdm_pixels)])
        sm.tables["sdm_pixels"] = keep
        if float(settings.sdm_outer_width) > 0 and int(settings.sdm_outer_pixels) > 0:
            # the band beyond the outline (jaw, brows): the mesh sees only the face's side of it
            fd = float(np.hypot(*np.ptp(sm.frame.shape, axis=0)))
            band = outer_band(sm.frame, float(settings.sdm_outer_width) * fd)
            pick = np.random.default_rng(1235).permutation(len(band))[: int(settings.sdm_outer_pixels)]
            sm.tables["sdm_outer_w"] = band[np.sort(pick)]
        sdm_w = cascade_weights(sm, keep)
        F = sdm_w.shape[0] * channels
        rs = []
        starts = np.searchsorted(face, np.arange(n + 1))
        for _stage in range(stages):
            phi = np.empty((face.size, F + 1), dtype=np.float32)
            phi[:, -1] = 1.0
            tgt = np.empty((face.size, lv.B.shape[1]))
            sims = []
            for i in progress(range(n)):
                img = prepare_image(images[i], channels)
                for j in range(starts[i], starts[i + 1]):
                    im, kx, ky = level_image(img, sm.factor * model.view_diagonal / d0[j])
                    sl = to_level(cur[j], kx, ky)
                    A, t = lv.align(sl)
                    Ai = inv2(A)
                    tl = to_level(truth[j], kx, ky)
                    tgt[j] = (((tl - t) @ Ai.T) - ((sl - t) @ Ai.T)).ravel() @ lv.B
                    phi[j, :-1] = lv.sample(extractor(im), sl, sdm_w)
                    sims.append((kx, ky, A, t))
            rs.append(_ridge(phi, tgt, ridge))
            dp = (phi @ rs[-1].T).astype(np.float64)
            for j in range(face.size):
                kx, ky, A, t = sims[j]
                sl = to_level(cur[j], kx, ky)
                new, *_ = lv.project(sl + (lv.B @ dp[j]).reshape(P, 2) @ A.T, clip)
                cur[j] = (new + 0.5) / np.array([kx, ky]) - 0.5
            err = np.mean([nme(c, t) for c, t in zip(cur[:2000], truth[:2000])])
            log(f"regression scale {sm.factor:g} stage {_stage + 1}: training NME {err:.4f}")
        sm.tables["sdm_r"] = np.stack(rs)


def _ridge(phi: np.ndarray, tgt: np.ndarray, ridge: float) -> np.ndarray:
    """Ridge regression ``tgt ≈ phi R^T`` with an unpenalised bias (the last column of ``phi``,
    all ones); ``λ = ridge ×`` the mean feature energy. Solved on the smaller side: the
    ``(F+1)²`` normal equations when samples outnumber features, else the ``n²`` dual system of
    the centred data (the same minimiser) — feature textures have many more values than a few
    real faces give samples.

    Parameters
    ----------
    phi : ndarray, shape (n, F + 1) float32
    tgt : ndarray, shape (n, n_p)

    Returns
    -------
    R : ndarray, shape (n_p, F + 1) float32
    """
    n, F1 = phi.shape
    F = F1 - 1
    if n > F:
        G = (phi.T @ phi).astype(np.float64)
        lam = ridge * float(np.mean(np.diag(G)[:-1]))
        G[np.arange(F), np.arange(F)] += lam
        # float32 products: the sample matrix is never copied to float64
        R = np.linalg.solve(G, (phi.T @ tgt.astype(np.float32)).astype(np.float64)).T
        return R.astype(np.float32)
    X = phi[:, :-1]
    mu = X.mean(axis=0)
    Xc = X - mu
    t_mu = tgt.mean(axis=0)
    K = (Xc @ Xc.T).astype(np.float64)
    # the primal's λ: ridge × mean diagonal of X^T X (uncentred, as above)
    lam = ridge * float(np.einsum("ij,ij->", X, X, dtype=np.float64)) / F
    K[np.arange(n), np.arange(n)] += lam
    alpha = np.linalg.solve(K, tgt - t_mu)                       # (n, n_p)
    W = (Xc.T @ alpha.astype(np.float32)).T.astype(np.float64)  # (n_p, F)
    b = t_mu - W @ mu
    return np.concatenate([W, b[:, None]], axis=1).astype(np.float32)


def _select_plan(model: AAM, images, L, val_images, val_landmarks, errors,
                 settings: FitAAMSettings, rng, log) -> None:
    """Measure every combination of candidate algorithms per scale on held-out faces and keep the
    most accurate one within the time budget (among those within 1 % of the best score, the
    cheapest). Two initialisation sets are scored, equally weighted: the Haar detections (the
    deployment case) and perturbed truth from the broad ``sdm_spread`` Gaussian (worse starts, as
    in tracking or from another detector) — a plan that only copes with easy starts loses."""
    if val_images is None or val_landmarks is None or len(val_landmarks) == 0:
        pick = rng.permutation(len(L))[: int(settings.select_faces)]
        vi, vl = [images[i] for i in pick], L[pick]
    else:
        pick = rng.permutation(len(val_landmarks))[: int(settings.select_faces)]
        vi, vl = [val_images[i] for i in pick], np.asarray(val_landmarks, np.float64)[pick]
    sets = {}
    inits, truth, imgs = [], [], []
    detector = model.detector.primary      # as the box template was learned
    for im, t in zip(vi, vl):
        found = detector(np.asarray(im))
        j = match_box(found, t)
        if j >= 0:
            inits.append(init_shape_from_box(model, found[j]))
            truth.append(t)
            imgs.append(im)
    if len(inits) >= 10:
        sets["haar"] = (imgs, inits, truth)
    sc, rot, sh = (float(v) for v in settings.sdm_spread)
    e = np.column_stack([rng.normal(0, sc, len(vl)), rng.normal(0, np.deg2rad(rot), len(vl)),
                         rng.normal(0, sh, (len(vl), 2))])
    sets["perturbed"] = (list(vi), list(perturbed_inits(model.mean_shape, np.asarray(vl), e, rng,
                                                        jitter=0.0)), list(vl))
    iters = {a: ALGORITHMS[a].iterations(settings) for a in ALGORITHMS}
    cands = list(settings.candidates)
    table = []
    for combo in itertools.product(cands, repeat=len(model.scales)):
        plan = [{"algorithm": a, "iterations": iters[a]} for a in combo]
        row: dict[str, Any] = {"plan": list(combo)}
        ms, est = [], []
        for name, (imgs, inits, truth) in sets.items():
            errs = []
            for im, s_init, t in zip(imgs, inits, truth):
                r = fit_aam(model, im, s_init, plan=plan)
                errs.append(nme(r.landmarks, t))
                ms.append(r.time_ms)
                est.append(estimated_ms(model, plan, r.level_iterations))
            row[f"nme_mean_{name}"] = float(np.mean(errs))
            row[f"nme_median_{name}"] = float(np.median(errs))
        row["score"] = float(np.mean([row[f"nme_mean_{k}"] for k in sets]))
        row["ms_median"] = float(np.median(ms))
        row["est_ms_median"] = float(np.median(est))
        table.append(row)
    # the budget is applied to the deterministic cost estimate (same data, config and seed ->
    # same plan); the measured times are stored beside it
    budget = float(settings.time_budget_ms)
    ok = [r for r in table if r["est_ms_median"] <= budget] or table
    best = min(r["score"] for r in ok)
    near = [r for r in ok if r["score"] <= best * 1.01]
    chosen = min(near, key=lambda r: r["est_ms_median"])
    model.plan = [{"algorithm": a, "iterations": iters[a]} for a in chosen["plan"]]
    model.meta["selection"] = {"faces": len(vl), "inits": list(sets), "table": table,
                               "chosen": chosen["plan"]}
    log(f"fitting plan by measurement on {len(vl)} faces ({' + '.join(sets)} inits): "
        f"{' → '.join(chosen['plan'])}, mean NME {chosen['score']:.4f}, "
        f"{chosen['ms_median']:.2f} ms (estimated {chosen['est_ms_median']:.2f})")
