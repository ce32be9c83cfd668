"""AAM stage (issue 3): warps, model, PCA, fitting, detection failures, features, CLI errors;
settings, the fitter's workspace and algorithm classes, the stage function (issue 15)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from emoreact.cli.main import cli
from emoreact.pipeline import aam
from emoreact.pipeline.aam import FitAAMSettings
from emoreact.pipeline.artefacts import artefact_differences, read_artefact, write_artefact
from emoreact.pipeline.dataset import read_dataset, write_dataset
from emoreact.pipeline.errors import ConfigError
from emoreact.pipeline.registry import ARTEFACTS
from emoreact.pipeline.streams import stream

SMALL = FitAAMSettings(candidates=["poic", "aic", "sdm"], select_faces=12, sdm_perturbations=4,
                       sdm_stages=2, box_max_faces=60)


@pytest.fixture(scope="module")
def split(synthetic_dataset):
    ds = synthetic_dataset
    tr, va, te = ds.indices("train"), ds.indices("val"), ds.indices("test")
    return ds, tr, va, te


@pytest.fixture(scope="module")
def model(split):
    ds, tr, va, _ = split
    return aam.build_aam(ds.images[tr], ds.landmarks[tr], SMALL, np.random.default_rng(0),
                         val_images=ds.images[va], val_landmarks=ds.landmarks[va])


def _smooth_image(h=128, w=128):
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    return (128 + 60 * np.sin(xx / 9.0) * np.cos(yy / 7.0)).astype(np.float32)


def test_warp_round_trip(split, model):
    ds, tr, _, _ = split
    shape = ds.landmarks[tr[0]].astype(np.float64)
    frame = model.scales[-1].frame
    img = _smooth_image()
    tex = aam.sample_texture(img, frame, shape)[:, 0]
    back, mask = aam.warp_from_frame(tex, frame, shape, img.shape)
    inner = cv2.erode(mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    assert inner.sum() > 2000
    err = np.abs(back[inner] - img[inner])
    assert err.mean() < 1.5 and np.percentile(err, 99) < 8.0
    # a real (rendered) face: the texture survives the round trip where the mesh is defined
    face = ds.images[tr[0]].astype(np.float32)
    tex = aam.sample_texture(face, frame, shape)[:, 0]
    back, mask = aam.warp_from_frame(tex, frame, shape, face.shape)
    inner = cv2.erode(mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    assert np.abs(back[inner] - face[inner]).mean() < 6.0
    # and a wrong shape does not
    back2, m2 = aam.warp_from_frame(tex, frame, shape + [6.0, 0.0], face.shape)
    both = inner & m2
    assert np.abs(back2[both] - face[both]).mean() > np.abs(back[both] - face[both]).mean() + 2


def test_pca_keeps_asked_variance():
    rng = np.random.default_rng(1)
    spectrum = 1.0 / (1 + np.arange(40)) ** 1.5
    for n, D in ((60, 40), (30, 200)):
        basis = np.linalg.qr(rng.normal(size=(D, 40)))[0]
        X = ((rng.normal(size=(n, 40)) * np.sqrt(spectrum)) @ basis.T).astype(np.float32)
        X -= X.mean(0)
        total = float((X.astype(np.float64) ** 2).sum() / (n - 1))
        for frac in (0.5, 0.9, 0.99):
            modes, var, coeffs = aam.pca_rows(X, frac, 100)
            assert var.sum() / total >= frac - 1e-6
            assert var[:-1].sum() / total < frac           # the fewest modes that reach it
            assert np.allclose(modes.T @ modes, np.eye(modes.shape[1]), atol=1e-4)
            assert np.allclose(coeffs, X @ modes, atol=1e-3)
        _, v_gram, _ = aam.pca_rows(X, 0.999, 100)
        ref = np.linalg.svd(X.astype(np.float64), compute_uv=False) ** 2 / (n - 1)
        assert np.allclose(v_gram, ref[: v_gram.size], rtol=1e-3)


def test_shape_model_keeps_variance(split, model):
    ds, tr, _, _ = split
    aligned, mean = aam.generalised_procrustes(ds.landmarks[tr])
    total = ((aligned - mean) ** 2).sum() / (len(tr) - 1)
    kept = model.shape_var.sum() / total
    assert kept >= 0.95 and model.shape_var[:-1].sum() / total < 0.95


def test_combined_model_reproduces_training_faces(split):
    ds, tr, va, _ = split
    cfg = SMALL.replace(candidates=["poic"], appearance_variance=1.0, shape_variance=0.999,
                        max_shape_modes=100, texture_variance=0.9999)
    m = aam.build_aam(ds.images[tr[:40]], ds.landmarks[tr[:40]], cfg, np.random.default_rng(0))
    sm = m.scales[-1]
    for i in tr[:5]:
        truth = ds.landmarks[i].astype(np.float64)
        b_s, A, t = m.shape_params(truth)
        face = ds.images[i].astype(np.float32)
        k = m.diagonal / aam._fit.shape_diagonal(truth)
        im, kx, ky = aam._fit.level_image(face, k)
        g = aam.normalise_texture(aam.sample_texture(im, sm.frame, aam._fit.to_level(truth, kx, ky)).ravel())
        b_g = sm.tex_modes.T @ (g - sm.tex_mean)
        c = m.appearance_params(b_s, b_g)
        shape, tex = m.from_appearance(c)                   # Equ. 6-7
        back = aam.apply_similarity(A, t, shape)
        assert aam.nme(back, truth) < 0.01                  # landmarks of a training face
        np.testing.assert_allclose(tex, sm.tex_mean + sm.tex_modes @ b_g, atol=1e-3)
        assert np.sqrt(np.mean((tex - g) ** 2)) < 0.05      # its texture (normalised units)
    img, pts = m.synthesise(np.zeros(m.n_appearance))
    assert img.dtype == np.uint8 and img.std() > 5 and pts.shape == (m.n_points, 2)


@pytest.mark.parametrize("algorithm", ["poic", "aic", "sdm", "auto"])
def test_fit_recovers_truth_from_small_perturbation(split, model, algorithm):
    ds, _, _, te = split
    rng = np.random.default_rng(7)
    before, after = [], []
    for i in te[:12]:
        truth = ds.landmarks[i].astype(np.float64)
        ang = np.deg2rad(rng.normal(0, 2))
        R = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]]) * (1 + rng.normal(0, 0.02))
        c = truth.mean(0)
        init = (truth - c) @ R.T + c + rng.normal(0, 2.0, 2)
        plan = None if algorithm == "auto" else [{"algorithm": algorithm, "iterations": 20}] * 2
        r = aam.fit_aam(model, ds.images[i], init, plan=plan)
        before.append(aam.nme(init, truth))
        after.append(aam.nme(r.landmarks, truth))
        assert r.b_s.shape == (model.n_shape,) and r.c.shape == (model.n_appearance,)
    before, after = np.array(before), np.array(after)
    assert np.median(after) < 0.045 and np.median(after) < 0.7 * np.median(before)
    assert np.mean(after < before) >= 0.75


def test_any_point_count_and_colour(split):
    """A 48-point subset (XIN-REN) in colour builds and fits like the 68-point grey model."""
    ds, tr, _, te = split
    keep = np.setdiff1d(np.arange(17, 68), [27, 60, 64])
    assert keep.size == 48
    colour = np.stack([cv2.cvtColor(im, cv2.COLOR_GRAY2BGR) for im in ds.images[tr]])
    cfg = SMALL.replace(candidates=["sdm"], colour=True)
    m = aam.build_aam(colour, ds.landmarks[tr][:, keep], cfg, np.random.default_rng(2))
    assert m.n_points == 48 and m.channels == 3
    assert m.scales[-1].tex_mean.size == 3 * m.scales[-1].frame.n_pixels
    rng = np.random.default_rng(3)
    errs = []
    for i in te[:6]:
        truth = ds.landmarks[i][keep].astype(np.float64)
        init = truth + rng.normal(0, 1.5, 2)
        r = aam.fit_aam(m, cv2.cvtColor(ds.images[i], cv2.COLOR_GRAY2BGR), init)
        errs.append((aam.nme(init, truth), aam.nme(r.landmarks, truth)))
    errs = np.array(errs)
    assert np.median(errs[:, 1]) < np.median(errs[:, 0]) and np.median(errs[:, 1]) < 0.03


def test_residual_flags_failed_fits(split, model):
    ds, _, _, te = split
    good, bad = [], []
    for i in te[:10]:
        truth = ds.landmarks[i].astype(np.float64)
        c = truth.mean(0)
        good.append(aam.texture_residual(model, ds.images[i], truth))
        bad.append(aam.texture_residual(model, ds.images[i], (truth - c) * 0.7 + c + [8, -6]))
    good, bad = np.array(good), np.array(bad)
    assert np.mean(good <= model.residual_threshold) >= 0.7    # held-out faces at their truth pass
    assert (bad > model.residual_threshold).all()               # a badly placed shape never does
    assert (bad > good).all()


def test_fit_on_noise_stays_bounded(model):
    """No face at all: every algorithm returns finite landmarks of about the starting size and
    place (the per-level divergence guard), and the quality test flags the fit."""
    img = np.random.default_rng(4).integers(0, 256, (128, 128)).astype(np.uint8)
    init = aam.init_shape_from_box(model, np.array([30, 30, 64, 64]))
    for alg in ("poic", "aic", "sdm"):
        r = aam.fit_aam(model, img, init, plan=[{"algorithm": alg, "iterations": 20}] * 2)
        assert np.isfinite(r.landmarks).all()
        ratio = np.ptp(r.landmarks, axis=0).max() / np.ptp(init, axis=0).max()
        assert 1 / 2.3 < ratio < 2.3
        assert np.linalg.norm(r.landmarks.mean(0) - init.mean(0)) < 64
        assert not r.converged


def test_save_load_round_trip(tmp_path, split, model):
    ds, _, _, te = split
    p = aam.save_aam(tmp_path / "aam.h5", model)
    m2 = aam.load_aam(p)
    init = ds.landmarks[te[1]].astype(np.float64) + 3.0
    r1 = aam.fit_aam(model, ds.images[te[1]], init)
    r2 = aam.fit_aam(m2, ds.images[te[1]], init)
    assert m2.plan == model.plan
    np.testing.assert_allclose(r1.landmarks, r2.landmarks, atol=1e-4)
    np.testing.assert_allclose(r1.c, r2.c, atol=1e-4)


def test_detection_and_tracking(split, model):
    ds, _, _, te = split
    assert aam.detect_faces(np.full((128, 128), 120, np.uint8)).shape == (0, 4)
    img = ds.images[te[2]]
    boxes = aam.detect_faces(img)
    assert boxes.shape[1] == 4 and len(boxes) >= 1
    init = aam.init_shape_from_box(model, boxes[0])
    assert aam.nme(init, ds.landmarks[te[2]]) < 0.25
    tr = aam.AAMTracker(model, {})
    assert tr.update(np.full((128, 128), 90, np.uint8)) is None
    results = []
    for dx in (0, 1, 2, 3):
        frame = np.roll(img, dx, axis=1)
        results.append(tr.update(frame))
    assert all(r is not None for r in results)
    assert tr.detections == 2                            # the blank frame, then the first face only
    truth = ds.landmarks[te[2]] + [3, 0]
    assert aam.nme(results[-1].landmarks, truth) < 0.06
    # a fit from the last frame's runs the finest level only (track_levels, default 1), one
    # from the detector's box every level; track_levels = 0 runs every level throughout
    assert results[0].level_iterations[0] > 0
    assert all(r.level_iterations[0] == 0 for r in results[1:])
    full = aam.AAMTracker(model, {"track_levels": 0})
    again = [full.update(np.roll(img, dx, axis=1)) for dx in (0, 1, 2, 3)]
    assert all(r.level_iterations[0] > 0 for r in again)
    assert aam.nme(again[-1].landmarks, truth) < 0.06


def test_shape_features_invariant_and_meaningful(split):
    ds, tr, _, _ = split
    L = ds.landmarks[tr[:6]].astype(np.float64)
    f0, names = aam.shape_features(L)
    assert f0.shape == (6, len(names)) and np.isfinite(f0).all()
    ang = np.deg2rad(17)
    R = 1.7 * np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    f1, _ = aam.shape_features(L @ R.T + [30, -12])
    np.testing.assert_allclose(f0, f1, atol=1e-4)
    smile = L.copy()
    smile[:, [48, 54], 1] -= 4.0                          # mouth corners up (image y down)
    f2, _ = aam.shape_features(smile)
    j = names.index("mouth_corner_height")
    assert (f2[:, j] > f0[:, j] + 0.02).all()
    L[2] = np.nan
    f3, _ = aam.shape_features(L)
    assert np.isnan(f3[2]).all() and np.isfinite(f3[[0, 1, 3]]).all()


def _small_config(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text("[fit_aam]\ncandidates = [\"poic\", \"sdm\"]\nselect_faces = 10\n"
                 "sdm_perturbations = 3\nsdm_stages = 2\nbox_max_faces = 40\noverlay_faces = 6\n")
    return p


def test_cli_writes_features_and_reports_no_face(tmp_path, synthetic_dataset):
    ds = synthetic_dataset
    te = ds.indices("test")
    images = ds.images.copy()
    images[te[0]] = 127                                    # no face in this one
    ds2 = dataclasses.replace(ds, images=images)
    out = tmp_path / "out"
    write_dataset(out / "dataset.h5", ds2, config={"prepare": {}}, seed=0)
    runner = CliRunner()
    res = runner.invoke(cli, ["--out", str(out), "--config", str(_small_config(tmp_path)), "fit-aam"])
    assert res.exit_code == 0, res.output
    assert "no face found in" in res.output
    f = read_artefact(out / "features.h5", ARTEFACTS["features"])
    n = ds.n
    for name, shape in (("landmarks", (n, 68, 2)), ("residual", (n,)), ("converged", (n,)),
                        ("detected", (n,)), ("iterations", (n,)), ("time_ms", (n,)),
                        ("level", (n,)), ("label", (n,)), ("subject", (n,)), ("split", (n,))):
        assert f[name].shape == shape, name
    assert f["features"].shape[0] == n and len(f.attrs["feature_names"]) == f["features"].shape[1]
    assert f["b_s"].shape[0] == n and f["c"].shape[0] == n
    assert not f["detected"][te[0]] and np.isnan(f["features"][te[0]]).all()
    ok = f["detected"]
    assert ok.sum() >= 0.8 * n and np.isfinite(f["features"][ok]).all()
    assert np.nanmedian(f["nme"][ok]) < 0.06
    assert (out / "aam.h5").exists() and (out / "aam_model.png").exists() and (out / "aam_fits.png").exists()
    np.testing.assert_array_equal(f["split"], ds.split)
    # rerun: current, skipped; --model on other data fits without rebuilding
    res = runner.invoke(cli, ["--out", str(out), "--config", str(_small_config(tmp_path)), "fit-aam"])
    assert res.exit_code == 0 and "is current" in res.output
    other = tmp_path / "other"
    write_dataset(other / "dataset.h5", ds.select(te), config={"prepare": {}}, seed=0)
    before = (out / "aam.h5").stat().st_mtime_ns
    res = runner.invoke(cli, ["--out", str(out), "fit-aam", "--model", str(out / "aam.h5"),
                              "--data", str(other / "dataset.h5"), "--algorithm", "sdm,poic"])
    assert res.exit_code == 0, res.output
    g = read_artefact(other / "features.h5", ARTEFACTS["features"])
    assert g["landmarks"].shape[0] == len(te)
    assert [p["algorithm"] for p in g.attrs["plan"]] == ["sdm", "poic"]
    assert (out / "aam.h5").stat().st_mtime_ns == before


def test_cli_one_line_errors(tmp_path, synthetic_dataset_h5):
    runner = CliRunner()
    res = runner.invoke(cli, ["--out", str(tmp_path / "empty"), "fit-aam"])
    assert res.exit_code == 1
    assert res.output.strip().count("\n") == 0 and "no such data set" in res.output
    bad = write_artefact(tmp_path / "dataset.h5", ARTEFACTS["model"], {"x": np.zeros(3)})
    res = runner.invoke(cli, ["--out", str(tmp_path), "fit-aam"])
    assert res.exit_code == 1 and res.output.strip().count("\n") == 0
    assert f"expected schema '{ARTEFACTS['dataset'].schema}'" in res.output
    assert "Traceback" not in res.output
    res = runner.invoke(cli, ["--out", str(tmp_path), "fit-aam", "--model", str(tmp_path / "none.h5"),
                              "--data", str(bad)])
    assert res.exit_code == 1 and res.output.strip().count("\n") == 0
    res = runner.invoke(cli, ["--out", str(tmp_path), "fit-aam", "--scales", "1.0,0.5"])
    assert res.exit_code == 1 and res.output.strip().count("\n") == 0
    res = runner.invoke(cli, ["--out", str(tmp_path), "fit-aam", "--model", str(bad),
                              "--data", str(synthetic_dataset_h5)])
    assert res.exit_code == 1 and res.output.strip().count("\n") == 0
    assert f"expected schema '{ARTEFACTS['aam'].schema}'" in res.output


# ------------------------------------------------------------------ issue 15: settings, workspace

def test_settings_refuse_bad_values_and_unknown_keys():
    with pytest.raises(ConfigError, match="scales"):
        FitAAMSettings(scales=(1.0, 0.5))
    with pytest.raises(ConfigError, match="candidates"):
        FitAAMSettings(candidates=("poic", "lk"))
    with pytest.raises(ConfigError, match="algorithm"):
        FitAAMSettings(algorithm="poic,wiberg")
    with pytest.raises(ConfigError, match="tolerance"):
        FitAAMSettings(tolerance="zero")
    with pytest.raises(ConfigError, match="features"):
        FitAAMSettings(features="sift")
    with pytest.raises(ConfigError, match="image_diagonal"):
        FitAAMSettings(image_diagonal=10.0)
    with pytest.raises(ConfigError, match=r"unknown config key.*'nope'"):
        FitAAMSettings.from_config({"nope": 1})
    with pytest.raises(TypeError, match="FitAAMSettings"):
        aam.build_aam(np.zeros((3, 8, 8), np.uint8), np.zeros((3, 3, 2)), {"scales": [1.0]},
                      np.random.default_rng(0))
    s = FitAAMSettings(max_texture_modes=30, sdm_spread=[0.1, 2, 0.1])
    # values are kept as given (an int stays an int): the stored config text does not change
    assert s.as_config()["sdm_spread"] == [0.1, 2, 0.1]
    assert set(s.build_config()) == set(FitAAMSettings.keys()) - {"algorithm", "overlay_faces"}
    assert s.detector == aam.HaarDetector(1.05, 4, 0.2, 40.0)
    assert s.plan_names() is None and s.replace(algorithm="sdm, poic").plan_names() == ("sdm", "poic")


def test_fit_plan_names_classes_through_one_table(model, model_b):
    steps = aam.plan_steps([{"algorithm": "sdm", "iterations": 3},
                            {"algorithm": "aic", "iterations": 8}], 2)
    assert steps == [(aam.RegressionCascade, 3), (aam.AlternatingIC, 8)]
    assert issubclass(aam.ProjectOutIC, aam.InverseCompositional)
    assert issubclass(aam.AlternatingIC, aam.InverseCompositional)
    assert {c.name: c for c in aam.ALGORITHMS.values()} == aam.ALGORITHMS
    with pytest.raises(ConfigError, match="unknown AAM fitting algorithm"):
        aam.plan_steps([{"algorithm": "lk", "iterations": 3}] * 2, 2)
    with pytest.raises(ConfigError, match="2 scales"):
        aam.plan_steps([{"algorithm": "aic", "iterations": 3}], 2)
    plan = aam.fit_plan(model, SMALL.replace(algorithm="sdm,aic"))
    assert plan == [{"algorithm": "sdm", "iterations": 2}, {"algorithm": "aic", "iterations": 8}]
    with pytest.raises(ConfigError, match="one per scale"):
        aam.fit_plan(model, SMALL.replace(algorithm="sdm,aic,poic"))
    with pytest.raises(ConfigError, match="no regression cascade"):     # before any fit
        aam.fit_plan(model_b, SMALL.replace(algorithm="sdm"))
    assert aam.fit_plan(model_b, SMALL.replace(algorithm="aic")) == [
        {"algorithm": "aic", "iterations": 8}]


def test_inverse_compositional_loop_runs_any_update(split, model):
    """The shared loop: one update per iteration, stops at ``tol`` or the limit; the update's
    step is composed onto the shape and projected."""
    ds, _, _, te = split
    lv = model.workspace.levels[-1]
    truth = ds.landmarks[te[0]].astype(np.float64)
    img = ds.images[te[0]].astype(np.float32)
    s0, *_ = lv.project(truth, 3.0)

    calls = []

    class Still(aam.InverseCompositional):
        name = "still"

        @staticmethod
        def update(lv, g):
            calls.append(g.shape)
            return np.zeros(lv.B.shape[1])

    s, n = Still.fit(lv, img, s0, 20, 3.0, np.inf)         # any step is below tol: one iteration
    assert n == 1 and calls == [lv.A0.shape]
    s, n = Still.fit(lv, img, s0, 7, 3.0, 0.0)             # none is: all of them
    assert n == 7 and len(calls) == 8

    class Shift(aam.InverseCompositional):
        name = "shift"

        @staticmethod
        def update(lv, g):
            return -lv.B.T @ np.tile([0.25, 0.0], lv.P)      # a quarter frame pixel right

    s, n = Shift.fit(lv, img, s0, 4, 3.0, 0.0)
    dx, dy = (s - s0).mean(axis=0)                         # the frame is about image-sized here
    assert n == 4 and 0.8 < dx < 1.25 and abs(dy) < 0.15
    # project-out IC through the same loop is what fit_aam runs
    s_po, n_po = aam.ProjectOutIC.fit(lv, img, s0 + [2.0, 1.0], 20, 3.0, 0.05)
    assert aam.nme(s_po, truth) < aam.nme(s0 + [2.0, 1.0], truth)


@pytest.fixture(scope="module")
def model_b(split):
    ds, tr, _, _ = split
    return aam.build_aam(ds.images[tr[:40]], ds.landmarks[tr[:40]],
                         FitAAMSettings(scales=[1.0], candidates=["poic"], diagonal=70.0,
                                        select_faces=4, box_max_faces=20),
                         np.random.default_rng(5))


def test_two_models_have_their_own_workspaces(split, model, model_b):
    import copy

    ds, _, _, te = split
    img = ds.images[te[3]]
    init = ds.landmarks[te[3]].astype(np.float64) + [2.5, -1.5]
    first = aam.fit_aam(model, img, init)
    ws_a, ws_b = model.workspace, model_b.workspace
    assert ws_a is model.workspace and ws_a.model is model and ws_b.model is model_b
    assert len(ws_a.levels) == 2 and len(ws_b.levels) == 1
    for la in ws_a.levels:
        for lb in ws_b.levels:
            for name in ("W", "A0", "A", "Ap", "R", "dwx", "s0", "lim"):
                assert not np.shares_memory(getattr(la, name), getattr(lb, name)), name
    other = aam.fit_aam(model_b, img, init)                  # fitting B leaves A as it was
    again = aam.fit_aam(model, img, init)
    np.testing.assert_array_equal(first.landmarks, again.landmarks)
    assert first.residual == again.residual
    assert other.landmarks.shape == first.landmarks.shape
    with pytest.raises(ValueError, match="another model"):
        aam.fit_aam(model_b, img, init, workspace=ws_a)
    twin = copy.copy(model)                                  # a copy builds its own
    assert twin.workspace is not ws_a and twin.workspace.model is twin
    np.testing.assert_array_equal(aam.fit_aam(twin, img, init).landmarks, first.landmarks)


def _tiny_config(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text("[fit_aam]\nscales = [1.0]\ncandidates = [\"poic\", \"sdm\"]\nselect_faces = 4\n"
                 "box_max_faces = 16\noverlay_faces = 2\nsdm_perturbations = 2\nsdm_stages = 1\n")
    return p


def test_library_call_and_cli_write_the_same_artefacts(tmp_path, synthetic_dataset_h5):
    import tomllib

    config = _tiny_config(tmp_path)
    out = tmp_path / "cli"
    out.mkdir()
    (out / "dataset.h5").write_bytes(synthetic_dataset_h5.read_bytes())
    res = CliRunner().invoke(cli, ["--quiet", "--seed", "3", "--out", str(out), "--config",
                                   str(config), "fit-aam"])
    assert res.exit_code == 0, res.output
    settings = FitAAMSettings.from_config(tomllib.loads(config.read_text())["fit_aam"])
    result = aam.build_and_fit(dataset=read_dataset(synthetic_dataset_h5), settings=settings,
                               rng_build=stream(3, "fit_aam.build"),
                               rng_figure=stream(3, "fit_aam.figure"))
    lib = tmp_path / "lib"
    written = result.write(lib / "aam.h5", lib / "features.h5", seed=3,
                           inputs=[synthetic_dataset_h5])
    assert {p.name for p in written} == {"aam.h5", "aam_model.png", "features.h5", "aam_fits.png"}
    assert artefact_differences(out / "aam.h5", lib / "aam.h5") == []
    assert artefact_differences(out / "features.h5", lib / "features.h5") == []
    f = read_artefact(lib / "features.h5", ARTEFACTS["features"])
    np.testing.assert_array_equal(f["landmarks"], result.arrays["landmarks"])
    assert f.attrs["plan"] == result.model.plan and len(result.model.plan) == 1
    assert result.summary().startswith(f"fit-aam: {result.n} faces, ")
    assert result.summary().endswith(f"-> {lib / 'features.h5'}")
    # a given model is fitted, not rebuilt or written
    again = aam.build_and_fit(dataset=read_dataset(synthetic_dataset_h5), settings=settings,
                              rng_build=stream(3, "fit_aam.build"), model=result.model)
    assert not again.built
    assert again.write(lib / "aam.h5", tmp_path / "again.h5")[0].name == "again.h5"
    np.testing.assert_array_equal(again.arrays["landmarks"], result.arrays["landmarks"])


def test_outer_band_extends_the_piecewise_affine_warp_beyond_the_outline(split, model):
    """The cascade's band outside the mesh: every point lies outside it, within the width, and is
    placed by an affine extension of a boundary triangle — exact for the mean shape itself and
    for any affine image of it, and moving with the outline when one jaw point moves."""
    from emoreact.pipeline.aam._warp import outer_band

    frame = model.scales[-1].frame
    w = outer_band(frame, 6.0)
    assert w.shape[1] == frame.shape.shape[0] and len(w) > 100
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-5)
    assert (np.count_nonzero(w, axis=1) <= 3).all() and (w < -1e-3).any()   # extrapolated
    pts = w.astype(np.float64) @ frame.shape
    mask = frame.mask
    ij = np.round(pts).astype(int)
    inside_grid = ((ij[:, 0] >= 0) & (ij[:, 0] < frame.width) & (ij[:, 1] >= 0)
                   & (ij[:, 1] < frame.height))
    assert not mask[ij[inside_grid, 1], ij[inside_grid, 0]].any()           # all outside the mesh
    from scipy.ndimage import distance_transform_edt
    pad = 8
    big = np.zeros((frame.height + 2 * pad, frame.width + 2 * pad), bool)
    big[pad:-pad, pad:-pad] = mask
    dist = distance_transform_edt(~big)
    assert dist[ij[:, 1] + pad, ij[:, 0] + pad].max() <= 6.0 + 1e-6
    # an affine image of the mean shape carries the band with it exactly
    M = np.array([[1.1, 0.2], [-0.1, 0.9]])
    t = np.array([5.0, -3.0])
    np.testing.assert_allclose(w @ (frame.shape @ M.T + t), pts @ M.T + t, atol=1e-3)
    # moving the chin moves the band points near it, not those by the brows
    chin = 8
    s2 = frame.shape.copy()
    s2[chin, 1] += 4.0
    moved = np.abs(w @ s2 - pts).max(axis=1)
    near_chin = np.linalg.norm(pts - frame.shape[chin], axis=1) < 4.0
    near_brow = np.linalg.norm(pts - frame.shape[19], axis=1) < 4.0
    assert moved[near_chin].min() > 0.5 and moved[near_brow].max() < 1e-6


def test_cascade_reads_the_outer_band_when_asked(split):
    """With ``sdm_outer_width`` the cascade's tables hold the band's weights and its regressors
    read them (one feature column per band point); without, the model is the mesh-only one."""
    ds, tr, va, te = split
    cfg = SMALL.replace(candidates=("sdm",), sdm_outer_width=0.06, sdm_outer_pixels=50)
    m = aam.build_aam(ds.images[tr[:60]], ds.landmarks[tr[:60]], cfg, np.random.default_rng(0))
    sm = m.scales[-1]
    assert sm.tables["sdm_outer_w"].shape == (50, 68)
    F = (sm.tables["sdm_pixels"].size + 50) * m.tex_channels
    assert sm.tables["sdm_r"].shape[-1] == F + 1
    lv = m.workspace.finest
    assert lv.sdm_w.shape == (sm.tables["sdm_pixels"].size + 50, 68)
    r = aam.fit_aam(m, ds.images[te[0]], ds.landmarks[te[0]] + 2.0)
    assert aam.nme(r.landmarks, ds.landmarks[te[0]]) < 0.08


def test_mirrored_fit_averages_the_fits_of_the_image_and_its_mirror(split, model, tmp_path):
    """``mirror=True``: the mean of the fit in the image and the fit in the mirrored image
    (mirrored start, iBUG relabelling) mapped back; so the pair is mirror-equivariant, and a
    model built with ``mirror_fit`` does it by default (kept through save/load)."""
    from emoreact.pipeline.augment import mirror_face as flip

    ds, tr, va, te = split
    assert not model.mirror_fit
    rng = np.random.default_rng(11)
    for i in te[:4]:
        init = ds.landmarks[i].astype(np.float64) + rng.normal(0, 2.0, 2)
        one = aam.fit_aam(model, ds.images[i], init, mirror=False)
        fimg, finit = flip(ds.images[i], init)
        other = aam.fit_aam(model, fimg, finit, mirror=False)
        _, back = flip(fimg, other.landmarks)
        pair = aam.fit_aam(model, ds.images[i], init, mirror=True)
        np.testing.assert_allclose(pair.landmarks, (one.landmarks + back) / 2, atol=1e-4)
        assert np.abs(one.landmarks - back).max() > 1e-3      # two different fits were averaged
        assert pair.iterations == one.iterations + other.iterations
        mirrored = aam.fit_aam(model, fimg, finit, mirror=True)
        np.testing.assert_allclose(flip(fimg, mirrored.landmarks)[1], pair.landmarks, atol=1e-4)
    m = aam.build_aam(ds.images[tr], ds.landmarks[tr], SMALL.replace(candidates=["sdm"],
                      mirror_fit=True), np.random.default_rng(0))
    assert m.mirror_fit
    aam.save_aam(tmp_path / "m.h5", m)
    back_m = aam.load_aam(tmp_path / "m.h5")
    assert back_m.mirror_fit
    init = ds.landmarks[te[0]].astype(np.float64)
    np.testing.assert_array_equal(aam.fit_aam(back_m, ds.images[te[0]], init).landmarks,
                                  aam.fit_aam(back_m, ds.images[te[0]], init, mirror=True).landmarks)
    with pytest.raises(ConfigError, match="68-point"):
        aam.build_aam(ds.images[tr], ds.landmarks[tr][:, :48], SMALL.replace(mirror_fit=True),
                      np.random.default_rng(0))


def test_a_small_face_in_a_large_frame_is_found_under_the_size_cap(split):
    """``min_size_frac`` alone would skip every face below 20 % of a large frame's shorter side;
    ``min_size_max_px`` caps that floor, and a tracker's own floor (``at_least``) still holds."""
    ds, _, _, te = split
    canvas = np.full((720, 1280), 128, np.uint8)
    face = ds.images[te[0]]                      # a 128 px face image: its face box is ~105 px
    h, w = face.shape
    canvas[300:300 + h, 600:600 + w] = face
    uncapped = aam.HaarDetector(1.05, 4, 0.2)
    capped = aam.HaarDetector(1.05, 4, 0.2, 64.0)
    assert uncapped.min_side(canvas.shape) == 144 and capped.min_side(canvas.shape) == 64
    assert len(uncapped(canvas)) == 0
    found = capped(canvas)
    assert len(found) >= 1 and 600 <= found[0, 0] + found[0, 2] / 2 <= 600 + w
    # a track of a 120 px face looks for faces of >= 0.7 x 120 px, whatever the cap
    assert capped.at_least(canvas.shape, 84.0).min_side(canvas.shape) == 84
    assert capped.at_least(canvas.shape, 30.0).min_side(canvas.shape) == 64
    # on a small frame the cap does not bind: the detector is the fraction's, as before
    assert capped.min_side((300, 400)) == 60 == uncapped.min_side((300, 400))
    assert capped.at_least((300, 400), 93.1).min_size_frac == uncapped.at_least((300, 400), 93.1).min_size_frac


def test_detection_in_a_window_finds_the_face_there_and_only_there(split):
    """``window`` scans part of the frame for the whole frame's face sizes and returns boxes in
    frame pixels; ``max_side`` drops larger faces."""
    ds, _, _, te = split
    canvas = np.full((300, 400), 128, np.uint8)
    face = ds.images[te[0]]
    h, w = face.shape
    canvas[90:90 + h, 200:200 + w] = face
    det = aam.HaarDetector(1.05, 4, 0.2, 64.0)
    whole = det(canvas)
    assert len(whole) >= 1
    x, y, bw, bh = whole[0]
    win = (int(x - 0.25 * bw), int(y - 0.25 * bh), int(x + 1.25 * bw) + 1, int(y + 1.25 * bh) + 1)
    inside = det(canvas, win)
    assert len(inside) >= 1
    # the same face, in frame pixels (the scan grid moves with the window: a few px)
    np.testing.assert_allclose(inside[0], whole[0], atol=0.06 * bw)
    assert len(det(canvas, (0, 0, 180, 300))) == 0            # the face is not in the left part
    assert len(det(canvas, (200, 90, 240, 130))) == 0          # smaller than the smallest face
    assert len(det(canvas, win, max_side=0.6 * bw)) == 0       # only faces larger than allowed


@pytest.mark.parametrize("name", ["grey", "igo", "hog"])
def test_mirrored_features_are_the_features_of_the_mirrored_image(name):
    """``FeatureImage.mirror`` (what the mirrored fit pair reads) equals the extractor run on
    the left-right flipped image: a wrong bin permutation or sign would break it."""
    rng = np.random.default_rng(4)
    img = cv2.GaussianBlur(rng.uniform(0, 255, (60, 47)).astype(np.float32), (0, 0), 1.5)
    f = aam.feature_extractor(name)
    np.testing.assert_allclose(f.mirror(f(img)), f(np.ascontiguousarray(img[:, ::-1])),
                               atol=1e-4 * max(1.0, float(np.abs(f(img)).max())))


def test_a_fit_in_a_large_image_reads_only_the_part_around_the_face(split, model):
    """A face in a large frame is fitted from a crop around it, resized only there: the fit is
    the same wherever that frame is cut, as long as the cut holds the crop (resizing the whole
    frame would put the level images on another pixel grid and change it)."""
    ds, _, _, te = split
    face = cv2.resize(ds.images[te[1]], None, fx=2.0, fy=2.0, interpolation=cv2.INTER_CUBIC)
    canvas = np.full((900, 1200), 110, np.uint8)
    canvas[300:300 + face.shape[0], 500:500 + face.shape[1]] = face
    init = (ds.landmarks[te[1]].astype(np.float64) + 0.5) * 2.0 - 0.5 + [500, 300]
    init += np.random.default_rng(2).normal(0, 3.0, 2)
    whole = aam.fit_aam(model, canvas, init, mirror=False)
    assert aam.nme(whole.landmarks.astype(np.float64),
                   (ds.landmarks[te[1]] + 0.5) * 2.0 - 0.5 + [500, 300]) < 0.1
    x0, y0 = 120, 60                           # a cut that still holds the fit's crop
    cut = aam.fit_aam(model, canvas[y0:, x0:], init - [x0, y0], mirror=False)
    np.testing.assert_allclose(cut.landmarks + [x0, y0], whole.landmarks, atol=1e-3)
    assert cut.residual == pytest.approx(whole.residual, abs=1e-6)


def test_the_default_cap_finds_a_small_face_in_a_large_frame_with_a_box_its_size(split):
    """A face whose Haar box is under the old 64 px cap (a person leaning back, far from a 720p
    camera) gets a box of its own size under the default cap: with 64 px the cascade could only
    answer with a larger box, whose fit the tracker's size check then refused."""
    from emoreact.pipeline.aam import FitAAMSettings

    ds, _, _, te = split
    canvas = np.full((720, 1280), 128, np.uint8)
    small = cv2.resize(ds.images[te[0]], (64, 64), interpolation=cv2.INTER_AREA)
    canvas[300:364, 600:664] = small
    free = aam.HaarDetector(1.05, 4, 0.2, 24.0)          # the cascade down to its own window
    boxes = free(canvas)
    assert len(boxes) >= 1 and boxes[0, 2] < 60, boxes    # the face's own box is under 64 px
    cap = FitAAMSettings().min_size_max_px
    assert cap <= boxes[0, 2]
    found = aam.HaarDetector(1.05, 4, 0.2, cap)(canvas)
    assert len(found) >= 1 and abs(found[0, 2] - boxes[0, 2]) <= 0.1 * boxes[0, 2]
    old = aam.HaarDetector(1.05, 4, 0.2, 64.0)(canvas)
    assert not len(old) or old[0, 2] >= 64


def test_a_fit_flagged_not_converged_is_retried_from_shifted_starts(split, model, tmp_path):
    """``retry``: a fit whose residual fails the quality test is fitted again from its start
    shifted by each fraction of its width along +x, -x, +y, -y, and the lowest-residual fit of
    them all is returned (a converged first fit is returned as it is); a model built with
    ``retry_shifts`` does it by default (kept through save/load)."""
    ds, tr, va, te = split
    i = te[0]
    truth = ds.landmarks[i].astype(np.float64)
    w = float(np.ptp(truth[:, 0]))
    starts = aam.retry_starts(truth, (0.1, 0.2))
    assert len(starts) == 8
    np.testing.assert_allclose(starts[1] - truth, np.tile([-0.1 * w, 0.0], (68, 1)))
    np.testing.assert_allclose(starts[6] - truth, np.tile([0.0, 0.2 * w], (68, 1)))
    # a start a third of the face off its centre: the cascade does not get back from there
    off = truth + np.array([0.35 * w, 0.0])
    first = aam.fit_aam(model, ds.images[i], off, retry=())
    assert not first.converged and first.starts == 1
    again = aam.fit_aam(model, ds.images[i], off, retry=(0.35,))
    assert again.starts == 5
    singles = [aam.fit_aam(model, ds.images[i], s, retry=()) for s in [off] + aam.retry_starts(off, (0.35,))]
    best = min(singles, key=lambda r: r.residual)
    np.testing.assert_array_equal(again.landmarks, best.landmarks)
    assert again.residual == best.residual < first.residual
    assert again.converged            # the -x start is the face itself
    assert aam.nme(again.landmarks, truth) < 0.05 < aam.nme(first.landmarks, truth)
    assert again.iterations == sum(r.iterations for r in singles)
    # a converged fit is not retried
    near = aam.fit_aam(model, ds.images[i], truth, retry=(0.35,))
    assert near.converged and near.starts == 1
    np.testing.assert_array_equal(near.landmarks, aam.fit_aam(model, ds.images[i], truth, retry=()).landmarks)
    # stored in the model: the default of its fits
    assert model.retry_shifts == ()
    m = aam.build_aam(ds.images[tr], ds.landmarks[tr], SMALL.replace(candidates=["sdm"],
                      retry_shifts=[0.35]), np.random.default_rng(0))
    aam.save_aam(tmp_path / "m.h5", m)
    back = aam.load_aam(tmp_path / "m.h5")
    assert back.retry_shifts == (0.35,)
    assert not aam.fit_aam(back, ds.images[i], off, retry=()).converged
    assert aam.fit_aam(back, ds.images[i], off).starts == 5
    for bad in ([0.0], [0.7], ["x"], 0.1):
        with pytest.raises(ConfigError, match="retry_shifts"):
            SMALL.replace(retry_shifts=bad)


REAL = Path(__file__).resolve().parents[2] / "shared" / "faces" / "images"   # as test_faces.py


@pytest.mark.skipif(not REAL.is_dir(), reason="../shared/faces is not beside the repository")
def test_a_fallback_cascade_answers_only_where_the_default_finds_no_face(tmp_path):
    """``fallback``: OpenCV's alt2 frontal-face cascade runs only where the default cascade finds
    no face. One of the real faces the default misses (a dark-skinned person, as the importer
    crops it) is then found, on the face; a blank image stays empty, and the detector stores
    the fallback only when it has one (older models read as none)."""
    import shutil

    from emoreact.pipeline.faces import PrepareSettings
    from emoreact.pipeline.importers import import_dataset

    stem = "dlibjohns_John_Salley_000194_02159572_face0"
    for ext in (".png", ".pts"):
        shutil.copy(REAL / (stem + ext), tmp_path / (stem + ext))
    ds = import_dataset(kind="pts", folder=tmp_path, settings=PrepareSettings(image_size=128),
                        rng=np.random.default_rng(0))
    img, pts = ds.images[0], ds.landmarks[0]
    plain = aam.HaarDetector(1.05, 4, 0.2, 40.0)
    alt2 = aam.HaarDetector(1.05, 4, 0.2, 40.0, fallback="haarcascade_frontalface_alt2")
    assert len(plain(img)) == 0
    found = alt2(img)
    assert len(found) == 1 and aam.match_box(found, pts) == 0
    assert len(alt2(np.full((128, 128), 120, np.uint8))) == 0
    assert alt2.primary == plain
    assert "fallback" not in plain.as_dict() and aam.HaarDetector(**alt2.as_dict()) == alt2
    s = FitAAMSettings(fallback_cascade="haarcascade_frontalface_alt2")
    assert s.detector.fallback == "haarcascade_frontalface_alt2"
    with pytest.raises(ConfigError, match="fallback_cascade"):
        FitAAMSettings(fallback_cascade="haarcascade_eye")


def test_a_model_with_damaged_retry_or_fallback_settings_is_refused(split, model, tmp_path):
    """``load_aam`` refuses retry shifts that are not fractions in (0, 0.5] and an unknown
    fallback cascade (one clear error instead of a failure mid-fit); ``fit_aam`` refuses such
    shifts given directly."""
    import copy

    from emoreact.pipeline.errors import ArtefactError, InputError

    ds, _, _, te = split
    for key, bad in (("retry_shifts", ["wide"]), ("retry_shifts", [0.9]),
                     ("detector", {**model.meta["detector"], "fallback": "../../my_cascade"})):
        m = copy.copy(model)
        m.meta = {**model.meta, key: bad}
        aam.save_aam(tmp_path / "bad.h5", m)
        with pytest.raises(ArtefactError, match="bad.h5"):
            aam.load_aam(tmp_path / "bad.h5")
    with pytest.raises(InputError, match="retry shifts"):
        aam.fit_aam(model, ds.images[te[0]], ds.landmarks[te[0]], retry=(float("nan"),))


def test_fit_of_the_finest_levels_only_skips_the_coarse_ones(split, model):
    """``levels=1`` runs only the finest level (a tracked start is already within its reach):
    the coarse level does no iteration, the fit still recovers the face from a start near it,
    and ``levels`` of the model's level count is the full fit, bit for bit."""
    ds, _, _, te = split
    assert len(model.scales) == 2
    rng = np.random.default_rng(3)
    errs = []
    for i in te[:6]:
        truth = ds.landmarks[i].astype(np.float64)
        init = truth + rng.normal(0, 1.0, 2)
        full = aam.fit_aam(model, ds.images[i], init)
        fine = aam.fit_aam(model, ds.images[i], init, levels=1)
        assert full.level_iterations[0] > 0 and fine.level_iterations[0] == 0
        assert fine.level_iterations[1] > 0 and fine.iterations == fine.level_iterations[1]
        assert np.abs(fine.landmarks - full.landmarks).max() > 1e-4   # another fit
        np.testing.assert_array_equal(
            aam.fit_aam(model, ds.images[i], init, levels=2).landmarks, full.landmarks)
        errs.append(aam.nme(fine.landmarks, truth))
    assert np.median(errs) < 0.045
