"""Identity normalisation (``[train] subject_baseline``): the per-person median baseline removes a
constant per-subject feature offset, survives the ``model.h5`` round trip, and react applies it.

Data: the documented random teacher of :mod:`emoreact.pipeline.emotion._synthetic`, with each
subject's features shifted by a subject constant ``c_s`` (the "identity" offset of e.g. a wider
mouth), written as ``features.h5`` through the artefact store.
"""

from __future__ import annotations

from types import SimpleNamespace

import h5py
import numpy as np
import pytest

from emoreact.pipeline.artefacts import write_artefact
from emoreact.pipeline.emotion import (
    Architecture,
    EmotionModel,
    TrainSettings,
    feature_baseline,
    feature_mode,
    load_emotion_model,
    load_features,
    person_baseline,
    subject_baselines,
    teacher_features,
    train_emotion,
)
from emoreact.pipeline.errors import ArtefactError, ConfigError, InputError
from emoreact.pipeline.registry import ARTEFACTS
from emoreact.pipeline.react import perceive
from emoreact.pipeline.react._frames import Frame

F = 8


def _features(path, shift: bool, seed=3):
    d = teacher_features(300, F, np.random.default_rng(seed), n_subjects=12)
    names = d.pop("feature_names")
    if shift:
        # a large subject constant (several feature sd): identity moves the features as much as
        # the level does
        c = np.random.default_rng(99).normal(0.0, 2.0, size=(12, F))
        d["features"] = (d["features"] + c[d["subject"]]).astype(np.float32)
    write_artefact(path, ARTEFACTS["features"], d, attrs={"feature_names": names})
    return load_features(path)


def _settings(baseline):
    # backprop: its result depends smoothly on the inputs (DE's selections could flip on a
    # float32 rounding difference), so "invariant" can be asserted to a tight tolerance
    return TrainSettings(method="backprop", units=6, bp_epochs=40, bp_patience=0, bp_batch=0,
                         subject_baseline=baseline)


def _train(splits, baseline, seed):
    return train_emotion(features=splits, settings=_settings(baseline),
                         rng=np.random.default_rng(seed))


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("baseline")
    return _features(tmp / "plain.h5", False), _features(tmp / "shifted.h5", True)


def test_subject_baselines_are_label_free_medians(pair):
    plain, _ = pair
    X = np.array([[1.0, 5.0], [3.0, np.nan], [2.0, 7.0], [10.0, 10.0], [12.0, 0.0]])
    subj = np.array([0, 0, 0, 1, 1])
    B = subject_baselines(X, subj, np.array([True, True, True, True, False]))
    np.testing.assert_array_equal(B[:3], [[1.5, 6.0]] * 3)  # the NaN row is no face: skipped
    np.testing.assert_array_equal(B[3:], [[10.0, 10.0]] * 2)  # an unusable row is not counted
    assert np.isnan(feature_baseline(np.full((2, 3), np.nan))).all()
    # each split's per-row baseline is the median of its subject's rows
    for k in ("train", "test"):
        s0 = plain.subject[k][0]
        rows = plain.subject[k] == s0
        np.testing.assert_allclose(plain.baseline[k][rows],
                                   np.median(plain.X[k][rows].astype(np.float64), axis=0)[None]
                                   .repeat(rows.sum(), 0))


def test_median_baseline_makes_predictions_invariant_to_a_subject_offset(pair):
    plain, shifted = pair
    out = {}
    for rule in ("none", "median"):
        out[rule] = (_train(plain, rule, 5).model, _train(shifted, rule, 5).model)
    a, b = out["median"]
    assert a.baseline == b.baseline == "median"
    np.testing.assert_allclose(a.test["pred"], b.test["pred"], atol=1e-3)
    # at use time too: one person's rows, baseline from the batch or given by the caller
    s0 = plain.subject["test"] == plain.subject["test"][0]
    Xa, Xb = plain.X["test"][s0], shifted.X["test"][s0]
    pa = a.predict(Xa)
    np.testing.assert_allclose(a.predict(Xb), pa, atol=1e-4)
    np.testing.assert_allclose(a.predict(Xb, baseline=feature_baseline(Xb)), pa, atol=1e-4)
    np.testing.assert_allclose(pa, a.test["pred"][s0], atol=1e-5)
    # without a baseline the same shift moves the predictions and costs accuracy
    a, b = out["none"]
    assert np.abs(a.test["pred"] - b.test["pred"]).max() > 0.3
    assert a.predict(Xb).tolist() != a.predict(Xa).tolist()
    assert out["median"][1].metrics["test"]["mae"] < b.metrics["test"]["mae"]


def test_round_trip_keeps_the_rule_and_refuses_misuse(pair, tmp_path):
    plain, _ = pair
    p = _train(plain, "median", 1).write(tmp_path / "model.h5", seed=0)
    loaded = load_emotion_model(p)
    assert loaded.baseline == "median"
    with h5py.File(p, "r") as f:
        assert f.attrs["subject_baseline"] == "median"
    X, B = plain.X["test"], plain.baseline["test"]
    np.testing.assert_array_equal(loaded.predict(X, baseline=B), loaded.test["pred"])
    with pytest.raises(InputError, match="baseline has shape"):
        loaded.predict(X, baseline=B[:, :3])
    bad = B.copy()
    bad[0, 0] = np.nan
    with pytest.raises(InputError, match="NaN"):
        loaded.predict(X, baseline=bad)
    none = _train(plain, "none", 1).model
    with pytest.raises(InputError, match="without a subject baseline"):
        none.predict(X, baseline=B)
    with pytest.raises(ConfigError, match="subject_baseline"):
        _settings("mean")
    with h5py.File(p, "a") as f:
        f.attrs["subject_baseline"] = "mode"
    with pytest.raises(ArtefactError, match="subject_baseline"):
        load_emotion_model(p)
    with h5py.File(p, "a") as f:  # a model written before the rule existed reads as "none"
        del f.attrs["subject_baseline"]
    assert load_emotion_model(p).baseline == "none"


class _Tracker:
    """Stands in for the AAM tracker: frame i's "fit" is landmarks whose first row carries the
    frame's features; frames listed in ``lost`` have no face."""

    def __init__(self, feats, lost):
        self.feats, self.lost, self.i, self.detections = feats, set(lost), 0, 0

    def update(self, gray):
        i, self.i = self.i, self.i + 1
        if i in self.lost:
            return None
        lm = np.zeros((68, 2), np.float32)
        lm[:F, 0] = self.feats[i]
        return SimpleNamespace(landmarks=lm, residual=0.1, converged=True, iterations=3)

    def reset(self):
        pass


def _features_fn(landmarks):
    return landmarks[:, :F, 0], [f"f{k}" for k in range(F)]


def _perceive(model, feats, lost, **kw):
    frames = [Frame(i, i / 25.0, np.zeros((8, 8, 3), np.uint8)) for i in range(len(feats))]
    return perceive(frames, _Tracker(feats, lost), model, lost_residual=0.9,
                    features_fn=_features_fn, **kw)


def test_react_reads_the_face_relative_to_the_tracked_persons_neutral():
    rng = np.random.default_rng(4)
    arch = Architecture(n_inputs=F, hidden=(5,), activation="tanh")
    w = rng.normal(0, 0.6, size=arch.n_weights).astype(np.float32)
    kw = dict(arch=arch, weights=w, x_mean=np.zeros(F), x_std=np.ones(F),
              feature_names=[f"f{k}" for k in range(F)])
    median, none = EmotionModel(**kw, baseline="median"), EmotionModel(**kw)
    feats = rng.normal(0, 1, size=(30, F)).astype(np.float32)
    lost = [0, 3, 4]
    face = np.setdiff1d(np.arange(30), lost)
    per = _perceive(median, feats, lost)
    # the default estimator is the mode near the median; "median" is the training rule
    base = feature_mode(feats[face])
    np.testing.assert_allclose(per.baseline, base, rtol=1e-6)
    np.testing.assert_allclose(_perceive(median, feats, lost, baseline_estimator="median").baseline,
                               np.median(feats[face].astype(np.float64), axis=0), rtol=1e-6)
    assert per.baseline_rows == face.size and np.isnan(per.raw_level[lost]).all()
    np.testing.assert_allclose(per.raw_level[face], median.predict(feats[face], baseline=base),
                               atol=1e-6)
    # another person (the same expressions on a face offset by a constant): the same levels
    shifted = (feats + rng.normal(0, 1.5, size=F)).astype(np.float32)
    np.testing.assert_allclose(_perceive(median, shifted, lost).raw_level[face],
                               per.raw_level[face], atol=1e-4)
    # ... which a model without the baseline reads differently, and it has none to report
    pn = _perceive(none, feats, lost)
    assert pn.baseline is None and pn.baseline_rows == 0
    assert np.abs(_perceive(none, shifted, lost).raw_level[face] - pn.raw_level[face]).max() > 0.05
    # causal: only the first N face frames (frames 1, 2, 5, 6, 7) shape the baseline
    pc = _perceive(median, feats, lost, baseline_frames=5)
    np.testing.assert_allclose(pc.baseline, feature_mode(feats[[1, 2, 5, 6, 7]]), rtol=1e-6)
    assert pc.baseline_rows == 5
    later = feats.copy()
    later[20:] += 3.0  # what comes after the first N face frames does not move the baseline
    np.testing.assert_allclose(_perceive(median, later, lost, baseline_frames=5).baseline,
                               pc.baseline, rtol=1e-6)


def test_the_mode_finds_the_neutral_that_a_held_expression_drags_the_median_from():
    rng = np.random.default_rng(7)
    expression = np.array([2.0, -1.5, 1.0, 0.0])  # where 35 % of the frames sit; neutral is 0
    X = np.vstack([rng.normal(0, 0.3, (65, 4)), rng.normal(expression, 0.3, (35, 4))])
    mode, median = feature_mode(X), feature_baseline(X)
    assert np.abs(mode).max() < 0.15
    assert np.linalg.norm(mode) < 0.5 * np.linalg.norm(median)
    # balanced excursions (every training subject): the mode stays at the neutral like the median
    B = np.vstack([rng.normal(0, 0.3, (50, 4)), rng.normal(expression, 0.3, (25, 4)),
                   rng.normal(-expression, 0.3, (25, 4))])
    assert np.abs(feature_mode(B)).max() < 0.15
    # moving the person moves their neutral with them; rows without a face are ignored
    c = np.array([5.0, -3.0, 0.5, 10.0])
    np.testing.assert_allclose(feature_mode(X + c), mode + c, atol=1e-9)
    Xn = np.vstack([X, np.full((3, 4), np.nan)])
    np.testing.assert_allclose(feature_mode(Xn), mode, atol=1e-12)
    assert np.isnan(feature_mode(np.full((2, 4), np.nan))).all()
    np.testing.assert_allclose(feature_mode(X[:1]), X[0])
    # a feature constant in most frames (MAD 0) keeps that value
    K = X.copy()
    K[:80, 3] = 1.25
    assert feature_mode(K)[3] == pytest.approx(1.25, abs=1e-9)
    # the bandwidth: wider tends to the mean (the held expression pulls it), and must be > 0
    assert np.linalg.norm(feature_mode(X, bandwidth=50.0) - X.mean(axis=0)) < 0.05
    with pytest.raises(InputError, match="bandwidth"):
        feature_mode(X, bandwidth=0.0)
    # one dispatcher for react's estimators
    np.testing.assert_allclose(person_baseline(X, "mode"), mode)
    np.testing.assert_allclose(person_baseline(X, "median"), median)
    with pytest.raises(InputError, match="neutral estimator"):
        person_baseline(X, "mean")


def test_react_settings_check_the_neutral_estimator():
    from emoreact.pipeline.react import ReactSettings

    assert ReactSettings().baseline_estimator == "mode"
    with pytest.raises(ConfigError, match="baseline_estimator"):
        ReactSettings(baseline_estimator="mean").validate()
    for bad in (0.0, -1.0, 101.0, float("nan")):
        with pytest.raises(ConfigError, match="baseline_bandwidth"):
            ReactSettings(baseline_bandwidth=bad).validate()
