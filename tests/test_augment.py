"""Augmentation of imported real faces (`prepare --source pts DIR --augment N`) and the pts
importer's subject rule. Faces here are drawn: dots at known landmark positions on a textured
background, so every check is against exact truth."""

import tomllib
from dataclasses import replace

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from emoreact.cli.main import cli
from emoreact.pipeline.artefacts import artefact_differences
from emoreact.pipeline.augment import (augment_faces, expression_target, jitter_face, mirror_face,
                                       transfer_expression)
from emoreact.pipeline.dataset import EXPRESSIONS, FaceDataset, read_dataset, subject_split
from emoreact.pipeline.errors import ConfigError
from emoreact.pipeline.faces import MIRROR, PrepareSettings, level_label, load_shape_model
from emoreact.pipeline.importers import import_dataset, subject_key
from emoreact.pipeline.streams import stream

SIZE = 128
#: well-separated landmarks, closed under the mirror permutation: jaw ends and chin, brow ends,
#: nose tip, eye outer corners, mouth corners, lower-lip centre
DOTS = np.array([0, 16, 8, 17, 26, 30, 36, 45, 48, 54, 57])


def _settings(copies: int = 1, image_size: int = 128, **kw) -> PrepareSettings:
    """The default ``[prepare]`` settings with ``augment = copies`` and ``augment_<key>`` = kw."""
    return PrepareSettings(augment=copies, image_size=image_size,
                           **{f"augment_{k}": v for k, v in kw.items()})


def _shape(iod=34.0, centre=(64.0, 66.0)) -> np.ndarray:
    return load_shape_model().mean * iod + np.array(centre)


def _dot_image(points: np.ndarray, idx=DOTS, seed=0, sigma=1.3) -> np.ndarray:
    """Dark, faintly textured background with a bright Gaussian dot at each chosen landmark."""
    rng = np.random.default_rng(seed)
    img = 20.0 + 8.0 * rng.random((SIZE, SIZE))
    yy, xx = np.mgrid[0:SIZE, 0:SIZE].astype(float)
    for x, y in points[idx]:
        img += 200.0 * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * sigma ** 2))
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _found(img: np.ndarray, guess: np.ndarray, r: int = 3) -> np.ndarray:
    """Intensity-weighted centre of the dot near ``guess`` (background subtracted)."""
    x0, y0 = np.rint(guess).astype(int)
    win = img[y0 - r:y0 + r + 1, x0 - r:x0 + r + 1].astype(float)
    win = np.maximum(win - 40.0, 0.0)
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    return np.array([x0 + (win * xx).sum() / win.sum(), y0 + (win * yy).sum() / win.sum()])


def _dataset(n_faces=6, seed=0) -> FaceDataset:
    """``n_faces`` dot faces of 3 subjects, split by subject, like a pts import (level unknown)."""
    rng = np.random.default_rng(seed)
    shapes = [_shape(iod=rng.uniform(30, 36), centre=rng.uniform(60, 68, 2))
              for _ in range(n_faces)]
    subject = np.arange(n_faces) // 2
    lms = np.stack(shapes).astype(np.float32)
    lo, hi = lms.min(axis=1), lms.max(axis=1)
    return FaceDataset(
        images=np.stack([_dot_image(s, seed=i) for i, s in enumerate(shapes)]), landmarks=lms,
        has_landmarks=np.ones(n_faces, bool), level=np.full(n_faces, np.nan),
        label=np.full(n_faces, -1), subject=subject,
        split=subject_split(subject, np.random.default_rng(1)), pose=np.full((n_faces, 3), np.nan),
        glasses=np.zeros(n_faces), box=np.concatenate([lo, hi - lo], axis=1),
        names=[f"face{i}.png" for i in range(n_faces)], markup="ibug68", source="pts")


# ------------------------------------------------------------------------------------- mirror


def test_mirror_permutation_is_the_ibug_involution():
    assert sorted(MIRROR) == list(range(68))
    np.testing.assert_array_equal(MIRROR[MIRROR], np.arange(68))
    for a, b in [(0, 16), (8, 8), (17, 26), (21, 22), (30, 30), (31, 35), (36, 45), (39, 42),
                 (37, 44), (41, 46), (48, 54), (51, 51), (57, 57), (60, 64), (62, 62), (65, 67)]:
        assert MIRROR[a] == b and MIRROR[b] == a


def test_mirror_face_twice_is_identity_and_eyes_swap_sides():
    pts = _shape(centre=(60.3, 66.0))
    img = _dot_image(pts)
    m_img, m_pts = mirror_face(img, pts)
    # point 36 (subject's right eye, outer corner) lands where the mirrored left outer corner is
    np.testing.assert_allclose(m_pts[36], [SIZE - 1 - pts[45, 0], pts[45, 1]], atol=1e-9)
    assert m_pts[36:42, 0].mean() < m_pts[42:48, 0].mean()   # right eye still on the image left
    for i in DOTS:  # the image moved with the points (to the pixel-centre convention)
        np.testing.assert_allclose(_found(m_img, m_pts[i]), m_pts[i], atol=0.3)
    back_img, back_pts = mirror_face(m_img, m_pts)
    np.testing.assert_array_equal(back_img, img)
    np.testing.assert_allclose(back_pts, pts, atol=1e-9)


# ------------------------------------------------------------------------------------- jitter


def test_landmarks_stay_exact_under_jitter():
    pts = _shape()
    img = _dot_image(pts)
    for scale, angle, shift in [(1.1, 12.0, (3.0, -2.5)), (0.9, -9.0, (-4.0, 1.5))]:
        out, moved = jitter_face(img, pts, scale=scale, angle_deg=angle, shift=shift)
        assert out.shape == img.shape and out.dtype == np.uint8
        err = [np.hypot(*(_found(out, moved[i]) - moved[i])) for i in DOTS]
        assert max(err) < 0.5, err
    # a positive angle turns the face clockwise on screen: its image-right side goes down
    _, moved = jitter_face(img, pts, scale=1.0, angle_deg=10.0, shift=(0, 0))
    assert moved[45, 1] > pts[45, 1] and moved[36, 1] < pts[36, 1]


def test_augmented_rows_have_exact_landmarks():
    ds = _dataset()
    aug = augment_faces(ds, rng=np.random.default_rng(5),
                        settings=_settings(3, photometric=False, expression_fraction=0.0))
    assert aug.n == ds.n * 4 and aug.images.shape[1:] == ds.images.shape[1:]
    assert any("mirror" in n for n in aug.names[ds.n:])
    for j in range(ds.n, aug.n):
        assert "jitter" in aug.names[j] or "mirror" in aug.names[j]
        err = [np.hypot(*(_found(aug.images[j], aug.landmarks[j, i]) - aug.landmarks[j, i]))
               for i in DOTS]
        assert max(err) < 1.0, (aug.names[j], err)
    lo, hi = aug.landmarks.min(axis=1), aug.landmarks.max(axis=1)
    np.testing.assert_allclose(aug.box, np.concatenate([lo, hi - lo], 1), atol=1e-4)


# -------------------------------------------------------------------------- expression transfer


def test_expression_transfer_moves_mouth_corners_and_only_the_face():
    pts = _shape()
    img = _dot_image(pts)
    iod = 34.0
    corners = [48, 54]
    for level, sign in [(5.0, -1), (1.0, +1)]:  # up (smaller y) when happy, down when sad
        out, moved = transfer_expression(img, pts, level)
        np.testing.assert_allclose(moved, expression_target(pts, level))
        dy = (moved[corners, 1] - pts[corners, 1]) / iod
        assert (sign * dy > 0.05).all(), dy
        for i in corners:  # the image followed the landmarks (the dot's centroid, stretched
            # unevenly around its vertex, lies within 1.5 px of it)
            dot = _found(out, moved[i])
            assert np.hypot(*(dot - moved[i])) < 1.5
            assert sign * (dot[1] - pts[i, 1]) > 0.6 * abs(moved[i, 1] - pts[i, 1])
        # the eyes' outer corners hardly move; the image corners and borders do not at all
        assert np.abs(moved[[36, 45]] - pts[[36, 45]]).max() < 0.1 * iod
        for block in (np.s_[:12, :12], np.s_[:12, -12:], np.s_[-12:, :12], np.s_[-12:, -12:],
                      np.s_[:, :3], np.s_[:, -3:], np.s_[:3, :], np.s_[-3:, :]):
            np.testing.assert_array_equal(out[block], img[block])
    same, at3 = transfer_expression(img, pts, 3.0)
    np.testing.assert_allclose(at3, pts, atol=1e-9)
    np.testing.assert_array_equal(same, img)


def test_expression_rows_get_the_target_level_and_class():
    ds = _dataset()
    aug = augment_faces(ds, rng=np.random.default_rng(2),
                        settings=_settings(4, expression_fraction=1.0, levels=[1.0, 5.0]))
    new = slice(ds.n, aug.n)
    assert set(aug.level[new].tolist()) <= {1.0, 5.0} and len(set(aug.level[new].tolist())) == 2
    np.testing.assert_array_equal(aug.label[new], level_label(aug.level[new]))
    assert set(aug.label[new].tolist()) == {EXPRESSIONS.index("sad"), EXPRESSIONS.index("happy")}
    for name, lv in zip(aug.names[new], aug.level[new]):
        assert f"level{lv:g}" in name
    assert aug.attrs["augment"]["source_level_assumed"] == 3.0
    assert "neutral" in aug.attrs["augment"]["note"]
    # without expression transfer the source's unknown level and class stay
    plain = augment_faces(ds, rng=np.random.default_rng(2),
                          settings=_settings(2, expression_fraction=0.0))
    assert np.isnan(plain.level).all() and (plain.label == -1).all()


# --------------------------------------------------------------- provenance, splits, determinism


def test_copies_keep_subject_and_split_and_originals_come_first():
    ds = _dataset()
    aug = augment_faces(ds, rng=np.random.default_rng(0), settings=_settings(3))
    src = np.repeat(np.arange(ds.n), 3)
    np.testing.assert_array_equal(aug.subject[ds.n:], ds.subject[src])
    np.testing.assert_array_equal(aug.split[ds.n:], ds.split[src])
    for name in ("images", "landmarks", "level", "label", "subject", "split", "names"):
        np.testing.assert_array_equal(getattr(aug, name)[:ds.n], getattr(ds, name))
    for code in range(3):  # still subject-disjoint
        inside = np.unique(aug.subject[aug.split == code])
        assert not np.intersect1d(inside, np.unique(aug.subject[aug.split != code])).size
    for j, i in enumerate(src):
        assert aug.names[ds.n + j].startswith(f"{ds.names[i]}#aug{j % 3}:")
    meta = aug.attrs["augment"]
    assert meta["copies"] == 3 and meta["n_original"] == ds.n and meta["n_augmented"] == 3 * ds.n
    assert meta["jitter"] == [0.05, 8.0, 0.04] and meta["mirror"] is True
    assert augment_faces(ds, rng=np.random.default_rng(0), settings=_settings(0)) is ds


def test_same_seed_same_arrays_other_seed_differs():
    ds = _dataset()
    a, b, c = (augment_faces(ds, rng=np.random.default_rng(s), settings=_settings(2))
               for s in (7, 7, 8))
    for name in ("images", "landmarks", "level", "label", "pose", "box", "names"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.images, c.images)


def test_photometric_keeps_landmarks_and_shape_in_colour():
    ds = _dataset(n_faces=2)
    ds = replace(ds, images=np.repeat(ds.images[..., None], 3, axis=3))
    aug = augment_faces(ds, rng=np.random.default_rng(1),
                        settings=_settings(3, mirror=False, jitter=[0.0, 0.0, 0.0],
                                           expression_fraction=0.0))
    assert aug.images.shape == (8, SIZE, SIZE, 3)
    np.testing.assert_array_equal(aug.landmarks[2:], np.repeat(ds.landmarks, 3, axis=0))
    assert all(n.split(":")[1] for n in aug.names[2:])          # some photometric op each
    assert not np.array_equal(aug.images[2], ds.images[0])


# --------------------------------------------------------------------------------- bad settings


@pytest.mark.parametrize("key, value, words", [
    ("augment_jitter", [0.05, 8.0], "augment_jitter"),
    ("augment_jitter", [-0.1, 8.0, 0.04], "augment_jitter"),
    ("augment_levels", [0.5, 4.0], "augment_levels"),
    ("augment_levels", ["happy"], "augment_levels"),
    ("augment_expression_fraction", 1.5, "augment_expression_fraction"),
    ("augment_mirror", 1, "augment_mirror"),
    ("augment", -1, "whole number"),
    ("augment", 2.0, "whole number"),
])
def test_bad_settings_are_config_errors_naming_the_key(key, value, words):
    with pytest.raises(ConfigError, match=words):
        PrepareSettings.from_config({key: value})


def test_the_augment_view_reads_the_prepare_keys_as_floats():
    view = PrepareSettings(augment_levels=[1, 5], augment_jitter=[0, 8, 0]).augmentation
    assert view.levels == (1.0, 5.0) and all(isinstance(v, float) for v in view.levels)
    assert view.jitter == (0.0, 8.0, 0.0) and view.any_jitter
    assert view.to_attrs() == {"mirror": True, "jitter": [0.0, 8.0, 0.0], "photometric": True,
                               "levels": [1.0, 5.0], "expression_fraction": 0.5}
    assert not PrepareSettings(augment_mirror=False,
                               augment_expression_fraction=0).augmentation.needs_68_points


def test_impossible_augmentations_are_config_errors():
    ds = _dataset(n_faces=2)
    with pytest.raises(ConfigError, match="every operation is off"):
        augment_faces(ds, rng=np.random.default_rng(0),
                      settings=_settings(1, mirror=False, jitter=[0, 0, 0], photometric=False,
                                         expression_fraction=0.0))
    with pytest.raises(ConfigError, match="augment_levels is empty"):
        _settings(levels=[])
    few = replace(ds, landmarks=ds.landmarks[:, :58], markup="imm58")
    with pytest.raises(ConfigError, match="68-point"):
        augment_faces(few, rng=np.random.default_rng(0), settings=_settings(1))
    ok = augment_faces(few, rng=np.random.default_rng(0),
                       settings=_settings(1, mirror=False, expression_fraction=0.0))
    assert ok.n == 4 and ok.n_points == 58


# ------------------------------------------------------------------------------------------ CLI


def _pts_folder(tmp_path, names):
    ds = _dataset(n_faces=len(names))
    folder = tmp_path / "faces"
    folder.mkdir()
    for img, pts, name in zip(ds.images, ds.landmarks, names):
        cv2.imwrite(str(folder / f"{name}.png"), img)
        rows = "\n".join(f"{x + 1:.3f} {y + 1:.3f}" for x, y in pts)
        (folder / f"{name}.pts").write_text(f"version: 1\nn_points: 68\n{{\n{rows}\n}}\n")
    return folder


def test_prepare_augment_through_the_cli(tmp_path):
    names = ["lfw_Jane_Doe_0001_face0", "lfw_Jane_Doe_0002_face0", "lfw_John_Roe_0001_face0",
             "lfw_John_Roe_0007_face0", "pic_2008_001009_face0", "pic_2008_001009_face1"]
    folder = _pts_folder(tmp_path, names)
    run = lambda *a: CliRunner().invoke(cli, [str(x) for x in a])  # noqa: E731
    out = tmp_path / "o"
    res = run("--out", out, "--seed", 3, "prepare", "--source", "pts", folder, "--size", 64,
              "--augment", 2)
    assert res.exit_code == 0, res.output
    assert res.output.count("\n") == 1 and "6 real + 12 augmented" in res.output
    ds = read_dataset(out / "dataset.h5")
    assert ds.n == 18 and ds.images.shape[1:] == (64, 64) and ds.attrs["augment"]["copies"] == 2
    assert len(np.unique(ds.subject)) == 3  # Jane Doe, John Roe, one photo of two faces
    assert "#aug1:" in ds.names[-1]
    again = run("--out", out, "--seed", 3, "prepare", "--source", "pts", folder, "--size", 64,
                "--augment", 2)
    assert again.exit_code == 0 and "is current" in again.output
    # the library call with the CLI's settings and streams writes the same artefact
    lib = import_dataset(kind="pts", folder=str(folder), settings=_settings(2, image_size=64),
                         rng=stream(3, "prepare.faces"), augment_rng=stream(3, "prepare.augment"))
    lib.write(tmp_path / "lib" / "dataset.h5", seed=3)
    assert artefact_differences(out / "dataset.h5", tmp_path / "lib" / "dataset.h5") == []
    # an augmented import stores the augment_* keys, a plain one does not depend on them
    from emoreact.pipeline.artefacts import read_header
    assert "augment_jitter" in read_header(out / "dataset.h5")["config"]
    assert run("--out", tmp_path / "plain", "prepare", "--source", "pts", folder).exit_code == 0
    plain = tomllib.loads(read_header(tmp_path / "plain" / "dataset.h5")["config"])["prepare"]
    assert not any(k.startswith("augment") for k in plain)
    for bad, words in [(["prepare", "--augment", 2], "needs landmarked real faces"),
                       (["prepare", "--source", "pts", folder, "--augment", -2], "whole number")]:
        res = run("--out", tmp_path / "bad", *bad)
        assert res.exit_code == 1 and words in res.output and res.output.count("\n") == 1
    assert not (tmp_path / "bad" / "dataset.h5").exists()


# ----------------------------------------------------------------------- importer subject rule


def test_subject_key_lfw_names_group_one_person():
    assert subject_key("dlibjohns_John_Salley_000179_02159509_face0") == "dlibjohns_John_Salley"
    assert subject_key("dlibjohns_John_Salley_000183_02159543_face0") == "dlibjohns_John_Salley"
    assert subject_key("George_W_Bush_0001") == "George_W_Bush"
    assert subject_key("Madonna_0003") == "Madonna"
    # a lower-case token before the digits: a photo id, kept
    assert subject_key("dlibsrc_2008_001009_face0") == "dlibsrc_2008_001009"
    assert subject_key("ocvcontrib_arnie_30_30_200_200_face0") == "ocvcontrib_arnie_30_30_200_200"
    assert subject_key("ocvcontrib_227943776_1_face0") == "ocvcontrib_227943776_1"
    assert subject_key("clmvid_cap12_edit_f00148_face0") == "clmvid_cap12_edit"
    assert subject_key("photo_f00148_face0") == "photo"


def test_pts_import_groups_lfw_names_into_subjects(tmp_path):
    folder = _pts_folder(tmp_path, ["x_John_Salley_000179_02159509_face0",
                                    "x_John_Salley_000183_02159543_face0",
                                    "x_Ann_Lee_0001_face0", "y_2008_001009_face0",
                                    "y_2008_001009_face1", "y_2008_001010_face0"])
    ds = import_dataset(kind="pts", folder=folder, settings=PrepareSettings(image_size=48),
                        rng=np.random.default_rng(0))
    by_name = dict(zip(ds.names, ds.subject))
    assert by_name["x_John_Salley_000179_02159509_face0.png"] == \
        by_name["x_John_Salley_000183_02159543_face0.png"]
    assert by_name["y_2008_001009_face0.png"] == by_name["y_2008_001009_face1.png"]
    assert by_name["y_2008_001010_face0.png"] != by_name["y_2008_001009_face0.png"]
    assert len(np.unique(ds.subject)) == 4
