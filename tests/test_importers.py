"""Real-data importers (pts, CMU, IMM) on small fixture files written here, and on the real faces
in ../shared/faces/images when that folder exists."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from emoreact.pipeline.dataset import EXPRESSIONS, read_dataset, write_dataset
from emoreact.pipeline.errors import ConfigError, InputError
from emoreact.pipeline.faces import PrepareSettings
from emoreact.pipeline.importers import import_dataset, import_provenance, read_asf, read_pts
from emoreact.pipeline.registry import ARTEFACTS

SHARED_FACES = Path(__file__).resolve().parents[2] / "shared" / "faces" / "images"


def _import(kind, folder, rng, **settings):
    """``import_dataset`` with the default ``[prepare]`` settings changed by ``settings``."""
    return import_dataset(kind=kind, folder=folder, settings=PrepareSettings(**settings), rng=rng)


def _write_pts(path, pts):
    body = "\n".join(f"{x + 1:.3f} {y + 1:.3f}" for x, y in pts)  # files are 1-based
    path.write_text(f"version: 1\nn_points:  {len(pts)}\n{{\n{body}\n}}\n")


def _face_points(rng, n=68, centre=(100, 90), radius=40):
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = radius * (1 + 0.1 * rng.random(n))
    return np.stack([centre[0] + r * np.cos(ang), centre[1] + r * np.sin(ang)], 1)


def _pts_folder(tmp_path, k=6, n=68):
    rng = np.random.default_rng(0)
    folder = tmp_path / "pts"
    folder.mkdir()
    truth = {}
    for i in range(k):
        img = np.full((180, 200), 60, np.uint8)
        pts = _face_points(rng, n)
        # mark one landmark with a bright pixel: it must land on the stored point after the crop
        x0, y0 = np.round(pts[0]).astype(int)
        pts[0] = (x0, y0)
        img[y0 - 1:y0 + 2, x0 - 1:x0 + 2] = 255
        name = f"photo{i // 2}_face{i % 2}"
        cv2.imwrite(str(folder / f"{name}.png"), img)
        _write_pts(folder / f"{name}.pts", pts)
        truth[name] = pts
    return folder, truth


def test_pts_import_crops_resizes_and_moves_landmarks(tmp_path):
    folder, _ = _pts_folder(tmp_path)
    ds = _import("pts", folder, np.random.default_rng(0), image_size=64)
    assert ds.n == 6 and ds.images.shape == (6, 64, 64) and ds.landmarks.shape == (6, 68, 2)
    assert ds.markup == "ibug68" and ds.has_landmarks.all() and np.isnan(ds.level).all()
    for img, pts in zip(ds.images, ds.landmarks):
        x, y = np.round(pts[0]).astype(int)
        assert img[y, x] > 150, "the marked pixel moved away from its landmark"
        # the crop is 1.6 x the landmark extent, centred
        extent = pts.max(0) - pts.min(0)
        assert abs(max(extent) * 1.6 - 64) < 1.0
    # faces of one photo share a subject, hence a split
    assert len(np.unique(ds.subject)) == 3
    for s in np.unique(ds.subject):
        assert len(np.unique(ds.split[ds.subject == s])) == 1


def test_pts_errors_name_the_file(tmp_path):
    folder, truth = _pts_folder(tmp_path)
    rng = np.random.default_rng(0)
    bad = folder / "photo0_face0.pts"
    bad.write_text("version: 1\nn_points: 68\n{\n1 2\n}\n")
    with pytest.raises(InputError, match=r"photo0_face0.pts: header says 68 points, file has 1"):
        _import("pts", folder, rng)
    bad.write_text("garbage")
    with pytest.raises(InputError, match="photo0_face0.pts: malformed"):
        _import("pts", folder, rng)
    _write_pts(bad, truth["photo0_face0"][:58])
    with pytest.raises(InputError, match="58 points, but earlier files have 68|68 points, but earlier files have 58"):
        _import("pts", folder, rng)
    _write_pts(bad, truth["photo0_face0"])
    (folder / "photo1_face0.png").write_bytes(b"not a png")
    with pytest.raises(InputError, match="photo1_face0.png: unreadable image"):
        _import("pts", folder, rng)
    with pytest.raises(InputError, match="no such folder"):
        _import("pts", tmp_path / "missing", rng)
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no images with a .pts file"):
        _import("pts", tmp_path / "empty", rng)
    with pytest.raises(InputError, match="unknown data set kind"):
        _import("xyz", folder, rng)


def test_read_pts_is_zero_based(tmp_path):
    p = tmp_path / "a.pts"
    _write_pts(p, np.array([[0.0, 0.0], [10.0, 5.0]]))
    np.testing.assert_allclose(read_pts(p), [[0, 0], [10, 5]], atol=1e-5)


def _cmu_folder(tmp_path, size=(120, 128), suffix=""):
    folder = tmp_path / "cmu" / "an2i"
    folder.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for user in ("an2i", "at33", "boland"):
        for expr in ("neutral", "happy", "sad", "angry"):
            for eyes in ("open", "sunglasses"):
                img = rng.integers(0, 255, size, dtype=np.uint8)
                cv2.imwrite(str(folder / f"{user}_straight_{expr}_{eyes}{suffix}.pgm"), img)
    return tmp_path / "cmu"


def test_cmu_import_maps_expressions_to_levels_and_classes(tmp_path):
    ds = _import("cmu", _cmu_folder(tmp_path), np.random.default_rng(0))
    assert ds.n == 24 and ds.images.shape == (24, 120, 128)
    assert ds.markup == "none" and not ds.has_landmarks.any() and ds.n_points == 0
    names = [EXPRESSIONS[c] for c in ds.label]
    assert set(names) == {"neutral", "happy", "sad", "angry"}
    level = dict(zip(names, ds.level))
    assert level["happy"] > level["neutral"] > level["sad"] and np.isnan(level["angry"])
    assert (ds.glasses[[("sunglasses" in n) for n in ds.names]] == 2).all()
    with pytest.raises(InputError, match="this stage needs 68-point landmarks|have no landmarks"):
        ds.require_landmarks(68)


def test_cmu_wrong_size_and_bad_names_are_errors(tmp_path):
    folder = _cmu_folder(tmp_path)
    odd = next(folder.rglob("*.pgm"))
    cv2.imwrite(str(odd), np.zeros((60, 64), np.uint8))
    with pytest.raises(InputError, match=rf"{odd.name}: image is 64×60, expected 128×120"):
        _import("cmu", folder, np.random.default_rng(0))
    (folder / "an2i" / "readme.pgm").write_bytes(b"P5")
    with pytest.raises(InputError, match="readme.pgm: not a CMU face file name"):
        _import("cmu", folder, np.random.default_rng(0))


def test_cmu_quarter_scale(tmp_path):
    ds = _import("cmu", _cmu_folder(tmp_path, (30, 32), "_4"), np.random.default_rng(0))
    assert ds.images.shape[1:] == (30, 32)


def _imm_folder(tmp_path):
    folder = tmp_path / "imm"
    folder.mkdir()
    rng = np.random.default_rng(0)
    for person in ("01", "02"):
        for kind in (1, 2):
            stem = f"{person}-{kind}m"
            cv2.imwrite(str(folder / f"{stem}.jpg"), rng.integers(0, 255, (480, 640, 3), np.uint8))
            pts = _face_points(rng, 58, centre=(320, 240), radius=120) / [640, 480]
            rows = "\n".join(f"0 0 {x:.5f} {y:.5f} {i} {max(i - 1, 0)} {i + 1}"
                             for i, (x, y) in enumerate(pts))
            (folder / f"{stem}.asf").write_text(f"# IMM\n58\n{rows}\n{stem}.jpg\n")
    return folder


def test_imm_import(tmp_path):
    ds = _import("imm", _imm_folder(tmp_path), np.random.default_rng(0), image_size=96)
    assert ds.n == 4 and ds.landmarks.shape == (4, 58, 2) and ds.markup == "imm58"
    assert len(np.unique(ds.subject)) == 2
    assert [EXPRESSIONS[c] for c in ds.label] == ["neutral", "happy"] * 2
    pts, name = read_asf(tmp_path / "imm" / "01-1m.asf")
    assert pts.shape == (58, 2) and name == "01-1m.jpg"
    (tmp_path / "imm" / "02-2m.asf").write_text("# broken\n58\n0 0 0.1\n")
    with pytest.raises(InputError, match="02-2m.asf: malformed .asf"):
        _import("imm", tmp_path / "imm", np.random.default_rng(0))


def test_dataset_round_trip_and_subject_disjoint_split(tmp_path):
    folder, _ = _pts_folder(tmp_path)
    ds = _import("pts", folder, np.random.default_rng(3), image_size=48)
    back = read_dataset(write_dataset(tmp_path / "d.h5", ds, config={"prepare": {}}, seed=3))
    for name in ("images", "landmarks", "subject", "split", "names"):
        np.testing.assert_array_equal(getattr(back, name), getattr(ds, name))
    assert back.markup == ds.markup and back.source == "pts"


@pytest.mark.skipif(not SHARED_FACES.is_dir(), reason="../shared/faces/images is not present")
def test_imports_the_140_real_faces():
    ds = _import("pts", SHARED_FACES, np.random.default_rng(0))
    assert ds.n == 140 and ds.landmarks.shape == (140, 68, 2)
    inside = (ds.landmarks >= 0) & (ds.landmarks < 128)
    assert inside.all()
    # LFW-style names: each of the five "johns" is one subject (all of his chips in one split)
    for person in ("John_Salley", "John_Savage", "John_Schneider", "John_Shimkus", "John_Simm"):
        rows = np.array([person in n for n in ds.names])
        assert rows.sum() == 11 and len(np.unique(ds.subject[rows])) == 1, person
    assert len(np.unique(ds.subject)) == 24
    for code in range(3):
        others = np.unique(ds.subject[ds.split != code])
        assert not np.intersect1d(np.unique(ds.subject[ds.split == code]), others).size


def test_import_records_its_settings_source_and_files_and_refuses_what_it_cannot_do(tmp_path):
    from emoreact.pipeline.artefacts import read_header

    folder, _ = _pts_folder(tmp_path)
    ds = import_dataset(kind="pts", folder=folder, settings=PrepareSettings(split=[1.0, 0.0, 0.0]),
                        rng=np.random.default_rng(0))
    assert (ds.split == 0).all()  # [prepare] split is honoured: every subject trains
    prov = ds.provenance
    assert prov.config["source"] == {"kind": "pts", "folder": str(folder), "cmu_scale": ""}
    assert not any(k.startswith(("video_", "augment")) for k in prov.config["prepare"])
    assert [p.name for p in prov.inputs] == sorted(p.name for p in folder.iterdir())
    assert prov == import_provenance(kind="pts", folder=folder,
                                     settings=PrepareSettings(split=[1.0, 0.0, 0.0]))
    path, = ds.write(tmp_path / "o" / "dataset.h5", seed=7)
    head = read_header(path)
    assert head["seed"] == 7 and len(head["inputs"]) == 12 and "[source]" in head["config"]
    assert prov.is_current(path, ARTEFACTS["dataset"], seed=7)
    assert not prov.is_current(path, ARTEFACTS["dataset"], seed=8)
    with pytest.raises(ConfigError, match="needs landmarked real faces"):
        _import("cmu", _cmu_folder(tmp_path), np.random.default_rng(0), augment=1)
    with pytest.raises(ConfigError, match="augment_rng"):
        _import("pts", folder, np.random.default_rng(0), augment=1)
