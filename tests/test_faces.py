"""Synthetic faces: exact landmarks, determinism, Haar detectability, expression geometry, video."""

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from emoreact.pipeline.artefacts import read_artefact
from emoreact.pipeline.dataset import EXPRESSIONS, contact_sheet
from emoreact.pipeline.errors import ConfigError
from emoreact.pipeline.faces import (PrepareSettings, expression_landmarks, level_landmarks,
                                     load_shape_model, make_identity, render_dataset, render_one,
                                     render_video, sample_scene, shape_statistics)
from emoreact.pipeline.registry import ARTEFACTS
from emoreact.pipeline.faces._render import TEETH
from emoreact.pipeline.faces._shape import build_shape_modes

REAL = Path(__file__).resolve().parents[2] / "shared" / "faces" / "images"
HAAR = cv2.data.haarcascades + "haarcascade_frontalface_default.xml"
BG = np.array([0, 255, 0], np.uint8)  # a background no skin tone is close to


def _clean(seed, expression=None, value=3.0, pose=(0.0, 0.0, 0.0), size=128):
    """A clean (unshaded, unblurred, noiseless) colour render on a flat green background."""
    ident = replace(make_identity(seed), glasses=0)
    rng = np.random.default_rng(seed)
    scene = sample_scene(rng, PrepareSettings(), (size, size))
    scene.pose = np.asarray(pose, float)
    scene.sunglasses = False
    bg = np.empty((size, size, 3), np.uint8)
    bg[:] = BG
    img, lm = render_one(ident, expression, value, scene, (size, size), bg, rng, color=True,
                         clean=True)
    return ident, img, lm


def _not_skin(img, skin, tol=14.0):
    return np.abs(img.astype(float) - skin).sum(axis=2) > tol


@pytest.mark.parametrize("seed,level,pose", [(1, 3.0, (0, 0, 0)), (2, 4.6, (12, -8, 10)),
                                             (3, 1.3, (-14, 6, -9)), (4, 5.0, (5, 12, 3))])
def test_lip_contour_and_corners_are_the_stored_points(seed, level, pose):
    ident, img, lm = _clean(seed, None, level, pose)
    outer = lm[48:60]
    x0, y0 = np.floor(outer.min(axis=0)).astype(int) - 4
    x1, y1 = np.ceil(outer.max(axis=0)).astype(int) + 5
    y0 = max(y0, int(np.ceil(lm[31:36, 1].max())) + 1)  # exclude the nostrils
    # pixels at least half-covered by lip (or mouth) vs the stored contour's half-coverage area
    half = 0.5 * np.abs(ident.skin - ident.lip).sum()
    roi = _not_skin(img[y0:y1, x0:x1], ident.skin, half)
    roi |= np.abs(img[y0:y1, x0:x1].astype(float) - TEETH).sum(axis=2) < 15  # open mouth
    drawn = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.fillPoly(drawn, [np.round((outer - [x0, y0]) * 16).astype(np.int32)], 255, cv2.LINE_AA, 4)
    drawn = drawn > 127
    roi &= cv2.dilate(drawn.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    iou = (roi & drawn).sum() / (roi | drawn).sum()
    assert iou > 0.89, iou
    cols = np.flatnonzero(roi.any(axis=0)) + x0
    assert abs(cols.min() - lm[48, 0]) <= 1.0 and abs(cols.max() - lm[54, 0]) <= 1.0
    # the corner pixel itself is lip-coloured, a pixel 2 px beyond it is skin
    for corner, out in ((48, -2.0), (54, 2.0)):
        x, y = lm[corner]
        assert _not_skin(img[int(round(y)), int(round(x))][None, None], ident.skin, 6)[0, 0]
        assert not _not_skin(img[int(round(y)), int(round(x + out))][None, None], ident.skin)[0, 0]


@pytest.mark.parametrize("seed,pose", [(5, (0, 0, 0)), (6, (10, 5, -12))])
def test_eye_corners_brows_jaw_and_nose_sit_on_the_stored_points(seed, pose):
    ident, img, lm = _clean(seed, None, 3.0, pose)
    for a, b in ((36, 39), (42, 45)):  # along the rows through each corner, the eye ends there
        for corner, step in ((a, -1), (b, 1)):
            x, y = lm[corner]
            rows = img[int(round(y)) - 1:int(round(y)) + 2]
            xs = np.arange(int(round(x)) - 6 * step, int(round(x)) + 4 * step, step)
            dark = _not_skin(rows[:, xs], ident.skin, 40).any(axis=0)
            last = xs[np.flatnonzero(dark)[-1]]  # outermost eye pixel in scan direction
            assert abs(last - x) <= 1.0, (corner, last, x)
    px = lambda p: img[int(round(p[1])), int(round(p[0]))].astype(float)  # noqa: E731
    # (OpenCV's anti-aliased fill spreads an edge over about one pixel on either side)
    for i in (40, 41, 46, 47):  # lower lids: eye just above, skin just below
        assert np.abs(px(lm[i] + [0, 2.0]) - ident.skin).sum() < 10, i
        assert np.abs(px(lm[i] - [0, 1.0]) - ident.skin).sum() > 25, i
    for i in (37, 38, 43, 44):  # upper lids: dark lash line just above, eye just below
        assert px(lm[i] - [0, 1.0]).sum() < ident.skin.sum() - 120, i
        assert np.abs(px(lm[i] + [0, 1.0]) - ident.skin).sum() > 25, i
    for i in range(17, 27):  # brow points are brow-coloured (the tapered ends at least half)
        x, y = np.round(lm[i]).astype(int)
        err = np.abs(img[y, x].astype(float) - ident.brow).sum()
        limit = 40 if i not in (17, 21, 22, 26) else 0.5 * np.abs(ident.skin - ident.brow).sum()
        assert err < limit, i
    x, y = np.round(lm[33]).astype(int)  # nose base line
    assert img[y, x].astype(float).sum() < ident.skin.sum() - 30
    for i in (28, 29):  # the lit nose ridge
        x, y = np.round(lm[i]).astype(int)
        assert img[y, x].astype(float).sum() > ident.skin.sum() + 15, i
    c = lm[:17].mean(axis=0)
    for i in range(4, 13):  # just inside the jaw line is skin, just outside is not
        u = (lm[i] - c) / np.linalg.norm(lm[i] - c)
        xi, yi = np.round(lm[i] - 1.6 * u).astype(int)
        xo, yo = np.round(lm[i] + 1.6 * u).astype(int)
        assert np.abs(img[yi, xi].astype(float) - ident.skin).sum() < 8, i
        assert np.abs(img[yo, xo].astype(float) - ident.skin).sum() > 14, i


def _render(seed, **settings):
    return render_dataset(settings=PrepareSettings(**settings), rng=np.random.default_rng(seed))


def test_same_seed_same_arrays_and_different_seed_differs():
    cfg = {"subjects": 3, "images_per_subject": 4, "image_size": 96}
    a = _render(11, **cfg)
    b = _render(11, **cfg)
    c = _render(12, **cfg)
    for name in ("images", "landmarks", "level", "label", "subject", "split", "pose", "glasses",
                 "box"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert not np.array_equal(a.images, c.images)
    assert a.images.shape == (12, 96, 96) and a.landmarks.shape == (12, 68, 2)
    col = _render(11, **dict(cfg, color=True, subjects=1))
    assert col.images.shape == (4, 96, 96, 3)


def _haar_hits(images, boxes):
    casc = cv2.CascadeClassifier(HAAR)
    hits = []
    for img, (bx, by, bw, bh) in zip(images, boxes):
        found = casc.detectMultiScale(img, scaleFactor=1.1, minNeighbors=3, minSize=(24, 24))
        cx, cy = bx + bw / 2, by + bh / 2
        hits.append(any(x <= cx <= x + w and y <= cy <= y + h and 0.6 <= w / bw <= 2.2
                        for x, y, w, h in found))
    return np.array(hits)


def test_haar_cascade_finds_at_least_95_percent_of_test_faces():
    ds = _render(3, subjects=25, images_per_subject=20)
    test = ds.indices("test")
    assert len(test) >= 100
    hits = _haar_hits(ds.images[test], ds.box[test])
    assert hits.mean() >= 0.95, f"Haar found {hits.mean():.1%} of {len(test)} test faces"


def _geometry(lm):
    """Face-frame measures (IOD units, 'up' positive) of landmark sequences (T, 68, 2)."""
    er, el = lm[:, 36:42].mean(axis=1), lm[:, 42:48].mean(axis=1)
    iod = np.linalg.norm(el - er, axis=1)
    eye_y = lm[:, [36, 39, 42, 45], 1].mean(axis=1)  # eye corners do not move with expression
    mid_lip_y = 0.5 * (lm[:, 62, 1] + lm[:, 66, 1])
    return {
        "corner_up": (mid_lip_y - 0.5 * (lm[:, 48, 1] + lm[:, 54, 1])) / iod,
        "width": (lm[:, 54, 0] - lm[:, 48, 0]) / iod,
        "inner_brow": (eye_y - 0.5 * (lm[:, 21, 1] + lm[:, 22, 1])) / iod,
        "obliquity": (0.5 * (lm[:, 17, 1] + lm[:, 26, 1]) - 0.5 * (lm[:, 21, 1] + lm[:, 22, 1])) / iod,
        "lower_lid": (lm[:, [40, 41, 46, 47], 1].mean(axis=1) - eye_y) / iod,
        "opening": (lm[:, 66, 1] - lm[:, 62, 1]) / iod,
        "cheek": -(lm[:, [2, 3, 13, 14], 1].mean(axis=1) - eye_y) / iod,
    }


@pytest.mark.parametrize("subject_seed", [0, 7, 123])
def test_expression_geometry_is_monotonic_in_level(subject_seed):
    levels = np.linspace(1, 5, 17)
    g = _geometry(level_landmarks(levels, np.random.default_rng(0), subject_seed=subject_seed))
    for name in ("corner_up", "width", "cheek"):
        assert (np.diff(g[name]) > 0).all(), name
    assert (np.diff(g["obliquity"]) < 0).all()
    assert (np.diff(g["inner_brow"]) <= 1e-9).all() and (np.diff(g["inner_brow"][:9]) < 0).all()
    assert (np.diff(g["lower_lid"]) < 0).all()  # lower lid rises towards the eye centre
    assert (np.diff(g["opening"]) >= -1e-9).all()
    assert g["opening"][levels <= 3.5].max() < 0.01 and g["opening"][-1] > 0.1
    assert g["corner_up"][0] < g["corner_up"][8] - 0.1 < g["corner_up"][-1] - 0.2


def test_other_expressions_and_per_subject_variation():
    rng = np.random.default_rng(0)
    t = np.array([0.0, 1.0])
    sur = _geometry(expression_landmarks("surprised", t, rng, subject_seed=4))
    ang = _geometry(expression_landmarks("angry", t, rng, subject_seed=4))
    assert sur["opening"][1] > sur["opening"][0] + 0.2
    assert sur["inner_brow"][1] > sur["inner_brow"][0] + 0.1
    assert ang["inner_brow"][1] < ang["inner_brow"][0] - 0.08
    with pytest.raises(ConfigError):
        expression_landmarks("bored", t, rng)
    with pytest.raises(ConfigError):
        level_landmarks(np.array([0.5]), rng)
    with pytest.raises(ConfigError):
        expression_landmarks("angry", np.array([np.nan]), rng)
    spans = [np.ptp(_geometry(level_landmarks(np.array([1.0, 5.0]), rng, subject_seed=s))
                    ["corner_up"]) for s in range(8)]
    assert max(spans) > 1.2 * min(spans)  # people differ in how strongly they show it
    # same person, same levels -> same points; jitter draws from rng
    a = level_landmarks(np.array([2.0, 4.0]), np.random.default_rng(1), subject_seed=9)
    np.testing.assert_array_equal(a, level_landmarks(np.array([2.0, 4.0]),
                                                     np.random.default_rng(2), subject_seed=9))


def test_labels_levels_and_subject_disjoint_splits(synthetic_dataset):
    ds = synthetic_dataset
    assert ds.n == 120 and ds.markup == "ibug68" and ds.has_landmarks.all()
    cont = np.isfinite(ds.level)
    other = np.isin(ds.label, [EXPRESSIONS.index(e) for e in
                               ("angry", "surprised", "fearful", "disgusted")])
    np.testing.assert_array_equal(cont, ~other)
    assert 0.2 <= other.mean() <= 0.3
    lv = ds.level[cont]
    assert lv.min() < 1.5 and lv.max() > 4.5
    exp_label = np.where(lv < 2.5, EXPRESSIONS.index("sad"),
                         np.where(lv > 3.5, EXPRESSIONS.index("happy"), EXPRESSIONS.index("neutral")))
    np.testing.assert_array_equal(ds.label[cont], exp_label)
    sets = [set(ds.subject[ds.split == k]) for k in range(3)]
    assert all(sets) and not (sets[0] & sets[1] or sets[0] & sets[2] or sets[1] & sets[2])
    assert (np.abs(ds.pose) <= 15.0 + 1e-6).all()
    lo, hi = ds.landmarks.min(axis=1), ds.landmarks.max(axis=1)
    np.testing.assert_allclose(ds.box, np.concatenate([lo, hi - lo], axis=1), atol=1e-4)
    assert (lo > 0).all() and (hi < 128).all()


def test_shipped_shape_modes_match_the_real_faces_and_generator_stats():
    model = load_shape_model()
    assert model.modes.shape[1:] == (68, 2) and (np.diff(model.variances) <= 0).all()
    gram = model.modes.reshape(model.n_modes, -1) @ model.modes.reshape(model.n_modes, -1).T
    np.testing.assert_allclose(gram, np.eye(model.n_modes), atol=1e-4)
    if not REAL.is_dir():
        pytest.skip("../shared/faces/images not present")
    from emoreact.pipeline.faces.build_modes import load_pts_folder

    real, _ = load_pts_folder(REAL)
    rebuilt = build_shape_modes(real, n_modes=model.n_modes)
    np.testing.assert_allclose(rebuilt["mean"], model.mean, atol=1e-4)
    gen = _render(5, subjects=20, images_per_subject=6)
    st = shape_statistics(gen.landmarks, real)
    assert st["mean_distance"] < 0.04  # IOD units
    assert 0.5 < st["variance_ratio"][3] < 2.0


def test_contact_sheet(synthetic_dataset, tmp_path):
    path = contact_sheet(synthetic_dataset, tmp_path / "sheet.png", n=16, cols=4)
    img = cv2.imread(str(path))
    assert img.shape == (4 * (256 + 28), 4 * 256, 3)


def test_synthetic_faces_refuse_sizes_and_augmentation_they_cannot_honour():
    for bad, words in [({"image_size": 20}, "32..1024 for synthetic"),
                       ({"image_size": 2048}, "32..1024 for synthetic"),
                       ({"augment": 1}, "needs landmarked real faces")]:
        with pytest.raises(ConfigError, match=words):
            _render(0, subjects=1, images_per_subject=1, **bad)


def test_video_decodes_and_truth_follows_schedule(tmp_path):
    settings = PrepareSettings(video_width=128, video_height=96, video_fps=10.0,
                               video_schedule="0:3, 0.5:1, 1.0:5")
    clip = render_video(path=tmp_path / "v.mp4", settings=settings, rng=np.random.default_rng(0))
    assert clip.n_frames == 11 and clip.summary() == "11 frames at 10 fps, levels 1.0..5.0"
    truth_path = clip.write(seed=0)
    assert truth_path == tmp_path / "v.h5"
    cap = cv2.VideoCapture(str(clip.path))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    assert len(frames) == 11 and frames[0].shape == (96, 128, 3)
    truth = read_artefact(truth_path, ARTEFACTS["video_truth"])
    np.testing.assert_allclose(truth["level"][[0, 5, 10]], [3, 1, 5], atol=1e-5)
    assert truth["landmarks"].shape == (11, 68, 2) and truth.attrs["fps"] == 10.0
    assert truth.attrs["video"] == "v.mp4" and "augment" not in truth.config
    assert not list(tmp_path.glob("*partial*"))
    again = render_video(path=tmp_path / "v2.mp4", settings=settings, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(again.landmarks, clip.landmarks)
    with pytest.raises(ConfigError, match=r"levels must lie in \[1, 5\]"):
        settings.replace(video_schedule="0:3, 2:9")
