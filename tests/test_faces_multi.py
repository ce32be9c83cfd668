"""``react --faces all`` (issue 11): several faces, each its own track with a stable id and its own
level trace, and one person the robots react to.

The clip: two 3-s synthetic people of ``render_video`` (160x120 each) side by side in one 320x120
folder of PNG frames (lossless, so each half is pixel for pixel the un-combined clip): a happy one
on the left, a sad one on the right. Models: the session's tiny model set (conftest.py).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from emoreact.cli.main import cli
from emoreact.pipeline.artefacts import read_artefact
from emoreact.pipeline.errors import ConfigError
from emoreact.pipeline.react import ReactionModels, ReactSettings, react_video
from emoreact.pipeline.react._faces import appearance, box_iou, choose_person

W = 160  # width of one person's clip
BAND = (1.3, 3.5)  # the tiny network reads a neutral face near 2: a band that holds it
HAPPY = "0:3, 0.8:3, 1.1:4.8, 2.2:4.8, 2.5:3, 3:3"
SAD = "0:3, 0.8:3, 1.1:1.2, 2.2:1.2, 2.5:3, 3:3"


def _person(folder: Path, schedule: str, seed: int) -> list[np.ndarray]:
    from emoreact.pipeline.faces import PrepareSettings, render_video
    from emoreact.pipeline.react import iter_frames

    path = folder / f"person{seed}.mp4"
    render_video(path=path, settings=PrepareSettings(video_width=W, video_height=120,
                                                     video_schedule=schedule),
                 rng=np.random.default_rng(seed)).write()
    return [f.image for f in iter_frames(path, 25.0, None)]


def _frames(folder: Path, images) -> Path:
    folder.mkdir(parents=True)
    for i, im in enumerate(images):
        cv2.imwrite(str(folder / f"{i:04d}.png"), im)
    return folder


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    """Folders of frames: ``left``/``right`` (each person alone), ``both`` (side by side),
    ``left_grey``/``right_grey`` (both's frame with the other person replaced by grey), and
    ``reid`` (both, the right person gone for 4 frames from frame 30, back at 34, then gone again
    at 55 and replaced by a third person from 59)."""
    root = tmp_path_factory.mktemp("faces_multi")
    happy, sad, third = _person(root, HAPPY, 1), _person(root, SAD, 2), _person(root, SAD, 4)
    n = min(len(happy), len(sad), len(third))
    grey = np.full_like(happy[0], 128)
    out = {"left": _frames(root / "left", happy[:n]), "right": _frames(root / "right", sad[:n]),
           "both": _frames(root / "both", [np.hstack([a, b]) for a, b in zip(happy, sad[:n])]),
           "left_grey": _frames(root / "left_grey", [np.hstack([a, grey]) for a in happy[:n]]),
           "right_grey": _frames(root / "right_grey", [np.hstack([grey, b]) for b in sad[:n]])}
    right = [grey if 30 <= i < 34 or 55 <= i < 59 else (third[i] if i >= 59 else sad[i])
             for i in range(n)]
    out["reid"] = _frames(root / "reid", [np.hstack([a, b]) for a, b in zip(happy, right)])
    return out


@pytest.fixture(scope="module")
def models(tiny_model_set):
    return ReactionModels.load(out=tiny_model_set, aam=tiny_model_set / "aam.h5")


def _react(clip, models, **kw):
    # the band's low edge sits just above the tiny network's sad reading (~1.0-1.3), so the sad
    # bout's excess beyond it is a few tenths for a few frames: the onset's evidence bound
    # (onset_evidence) is off here, the run length alone starts the gestures these tests follow
    return react_video(clip, models=models, settings=ReactSettings(
        annotate=False, neutral_band=BAND, onset_evidence=0.0, **kw))


@pytest.fixture(scope="module")
def singles(clips, models):
    """The default single-face reaction of each one-person clip."""
    return {k: _react(clips[k], models) for k in ("left", "right", "left_grey", "right_grey")}


@pytest.fixture(scope="module")
def multi(clips, models):
    return _react(clips["both"], models, faces="all")


def _same(a, b) -> None:
    for name in ("landmarks", "residual", "raw_level", "novelty", "face_found", "trusted",
                 "detected"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_each_face_is_its_own_track(multi, singles):
    faces = multi.faces
    assert faces.ids == [0, 1] and faces.merged == 0
    left, right = (faces.perceptions[k] for k in faces.ids)
    # ids never swap: face 0 is the left person on every frame, face 1 the right one
    assert left.face_found.all() and right.face_found.all()
    assert (left.box[:, 0] + left.box[:, 2] < W).all() and (right.box[:, 0] > W).all()
    # the other face changes nothing: each track is, bit for bit, the single-face reaction to
    # the same frames with the other person replaced by grey (detection, checks, fits, levels)
    _same(left, singles["left_grey"].perception)
    shifted = singles["right_grey"].perception
    _same(right, shifted)
    for k, single in ((0, singles["left_grey"]), (1, singles["right_grey"])):
        np.testing.assert_array_equal(faces.smoothed[k], single.smoothed)
    # against the un-combined clips: the same face at another place in a narrower frame. The
    # Haar cascade's scale pyramid and the AAM's per-level resampling of its fitting crop depend
    # on the frame's width and the face's offset, so the single-face chain itself moves a little
    # with the frame: the left person (same offset) is unchanged except on the frames where the
    # whole-frame detector ran (it may then pick the other of two nested boxes for that frame);
    # the right person (offset 160 px) moves by hundredths of a level
    alone = singles["left"].perception
    off = ~alone.detected
    np.testing.assert_array_equal(left.landmarks[off], alone.landmarks[off])
    assert np.abs(left.raw_level - alone.raw_level).max() < 0.6
    assert np.abs(faces.smoothed[0] - singles["left"].smoothed).max() < 0.2
    alone = singles["right"].perception
    d = np.abs(right.raw_level - alone.raw_level)
    assert np.median(d) < 0.005 and d.max() < 0.05
    assert np.abs(right.landmarks[..., 0] - W - alone.landmarks[..., 0]).max() < 0.5
    # the two people read as themselves: happy on the left, sad on the right
    assert np.nanmax(faces.smoothed[0]) > 4 and np.nanmin(faces.smoothed[1]) < 1.5


def test_the_person_drives_the_robots(multi, singles, clips, models):
    faces = multi.faces
    chosen, rule = choose_person(faces.perceptions, multi.settings, (2 * W, 120))
    assert (faces.person, faces.rule) == (chosen, rule) == (chosen, "largest")
    area = {k: np.median(p.box[:, 2] * p.box[:, 3]) for k, p in faces.perceptions.items()}
    assert area[faces.person] == max(area.values())
    by_id = {0: multi, 1: _react(clips["both"], models, faces="all", person="1")}
    if faces.person == 1:
        by_id[0] = _react(clips["both"], models, faces="all", person="0")
    for k, single in ((0, singles["left_grey"]), (1, singles["right_grey"])):
        r = by_id[k]
        assert r.faces.person == k and r.perception is r.faces.perceptions[k]
        # the chosen person's trace and nothing else drives both robots
        np.testing.assert_array_equal(r.smoothed, single.smoothed)
        np.testing.assert_array_equal(r.schedule.gesture, single.schedule.gesture)
        np.testing.assert_array_equal(r.hoap.q, single.hoap.q)
        np.testing.assert_array_equal(r.xinren.servos, single.xinren.servos)
    kinds = {k: [g.kind for g in r.schedule.gestures] for k, r in by_id.items()}
    assert "happy" in kinds[0] and "sad" in kinds[1] and "happy" not in kinds[1]
    # "centre": both are as far from the centre; the rule is then the lower id ... unless one is
    # nearer, which the rule's own arithmetic says
    k, rule = choose_person(faces.perceptions, multi.settings.replace(person="centre"),
                            (2 * W, 120))
    dist = {i: np.median(np.hypot(p.box[:, 0] + p.box[:, 2] / 2 - W,
                                  p.box[:, 1] + p.box[:, 3] / 2 - 60))
            for i, p in faces.perceptions.items()}
    assert rule == "centre" and dist[k] == min(dist.values())


def test_a_face_lost_for_a_moment_keeps_its_id_and_a_newcomer_gets_a_new_one(clips, models):
    r = _react(clips["reid"], models, faces="all")
    faces = r.faces
    assert faces.ids == [0, 1, 2] and faces.reidentified == 1
    found = {k: faces.perceptions[k].face_found for k in faces.ids}
    frames = np.arange(found[0].size)
    assert found[0].all()  # the left person, untouched by what happens beside them
    # the right person: gone on 30..33, found again as face 1, gone on 55..58
    assert not found[1][30:34].any() and found[1][34:55].all() and not found[1][55:].any()
    assert found[1][:30].all()
    # the third person, in the same place: another face (its appearance is not face 1's)
    assert (frames[found[2]] >= 59).all() and found[2][60:].all()
    for k in (1, 2):
        assert (faces.perceptions[k].box[found[k], 0] > W).all()


def test_cli_faces_all_writes_every_face(clips, tiny_model_set, tmp_path):
    out = tmp_path / "o"
    models = ["--aam", str(tiny_model_set / "aam.h5"), "--model", str(tiny_model_set / "model.h5"),
              "--trajectories", str(tiny_model_set / "trajectories.h5"),
              "--fk", str(tiny_model_set / "xinren_fk.h5")]
    run = lambda *a: CliRunner().invoke(cli, [  # noqa: E731
        "--out", str(out), "react", str(clips["both"]), "--no-video", "--neutral-band",
        *map(str, BAND), *models, *a])
    res = run("--faces", "all", "--person", "1")
    assert res.exit_code == 0, res.output
    assert "2 face(s), reacting to face 1 (id)" in res.output
    folder = out / "react" / "both"
    art = read_artefact(folder / "reaction.h5", "emoreact.reaction")
    n = art["time"].size
    assert list(art["faces/id"]) == [0, 1] and art.attrs["person_id"] == 1
    assert art["faces/raw_level"].shape == (2, n) and art["faces/landmarks"].shape == (2, n, 68, 2)
    # the file's per-frame arrays are the person's: face 1's
    np.testing.assert_array_equal(art["raw_level"], art["faces/raw_level"][1])
    np.testing.assert_array_equal(art["face_id"], np.where(art["face_found"], 1, -1))
    import csv

    with (folder / "frames.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == n and list(rows[0])[:2] == ["frame", "face_id"]
    assert {r["face_id"] for r in rows} == {"1"}
    with (folder / "faces.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == int(art["faces/face_found"].sum())
    got = np.array([float(r["raw_level"]) for r in rows if r["face_id"] == "0"])
    np.testing.assert_allclose(got, art["faces/raw_level"][0][art["faces/face_found"][0]],
                               rtol=1e-5)
    assert {r["person"] for r in rows if r["face_id"] == "1"} == {"1"}
    # an id no face has, or a rule that is not one: one clear line
    res = run("--faces", "all", "--person", "7")
    assert res.exit_code == 1 and "--person 7: no face has that id (faces: 0, 1)" in res.output
    res = run("--faces", "all", "--person", "tallest")
    assert res.exit_code == 1 and "[react] person / --person must be one of" in res.output


def test_settings_and_helpers():
    assert ReactSettings().person_id is None and ReactSettings(person="3").person_id == 3
    for bad in ({"person": "-1"}, {"person": "x"}, {"faces": "some"}, {"max_faces": 0},
                {"reid_similarity": 1.5}, {"reid_distance": 0.0}):
        with pytest.raises(ConfigError):
            ReactSettings(**bad)
    assert box_iou(np.array([0, 0, 2, 2.0]), np.array([1, 0, 2, 2.0])) == pytest.approx(1 / 3)
    g = np.random.default_rng(0).integers(0, 255, (40, 40)).astype(np.uint8)
    a = appearance(g, np.array([5, 5, 20, 20.0]))
    assert a.shape == (256,) and a @ a == pytest.approx(1, abs=1e-5)
    # brightness and contrast do not change the appearance
    b = appearance(np.clip(g * 0.5 + 40, 0, 255).astype(np.uint8), np.array([5, 5, 20, 20.0]))
    assert a @ b > 0.99


def test_one_face_all_is_the_default(clips, models, singles):
    """``faces = "all"`` on a one-person clip: the very reaction of the default, plus its face."""
    r = _react(clips["left"], models, faces="all")
    one = singles["left"]
    assert r.faces.ids == [0] and r.faces.person == 0
    _same(r.perception, one.perception)
    np.testing.assert_array_equal(r.smoothed, one.smoothed)
    np.testing.assert_array_equal(r.hoap.q, one.hoap.q)
