"""emoreact react: frames, smoothing, the reaction scheduler, drawing, outputs and the CLI."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from emoreact.pipeline.errors import ConfigError, InputError
from emoreact.pipeline.react import (
    VideoSink,
    annotate_frame,
    arm_points,
    exponential_level,
    iter_frames,
    kalman_level,
    plot_level,
    probe_video,
    schedule_reactions,
    ReactSettings,
    smooth_level,
    stick_figure,
    write_frames_csv,
)

FPS = 25.0
BAND = (2.5, 3.5)


def seed_law(level: float):
    """Seed 000 §4: sad 8 s at level 1 → 4 s at the band; happy 4 s at level 5 → 8 s at the band."""
    if BAND[0] <= level <= BAND[1]:
        return None, 0.0
    if level < BAND[0]:
        return "sad", 8.0 - 4.0 * (level - 1.0) / (BAND[0] - 1.0)
    return "happy", 4.0 + 4.0 * (5.0 - level) / (5.0 - BAND[1])


# ---------------------------------------------------------------------------------- smoothing


@pytest.mark.parametrize("kind", ["kalman", "exponential"])
def test_smoothing_suppresses_one_frame_outlier(kind):
    rng = np.random.default_rng(1)
    raw = 3.0 + rng.normal(0, 0.05, 200)
    raw[120] = 5.0  # one badly fitted frame, two levels off
    out = smooth_level(raw, FPS, ReactSettings(smoothing=kind))
    assert abs(out[120] - 3.0) < 0.35, out[118:124]
    assert np.nanmax(np.abs(out[100:] - 3.0)) < 0.35
    # ... and the outlier alone never leaves the neutral band, so no gesture starts
    sched = schedule_reactions(out, np.ones(200, bool), FPS, seed_law)
    assert sched.gestures == []


def test_onset_debounce_ignores_brief_excursions_but_not_sustained_ones():
    level = np.full(200, 3.0)
    level[40:43] = 4.5    # three frames out of the band: a stray reading
    level[120:] = 4.5     # a sustained happy face
    face = np.ones(200, bool)
    eager = schedule_reactions(level, face, FPS, seed_law)
    assert [g.start for g in eager.gestures][:1] == [40]
    calm = schedule_reactions(level, face, FPS, seed_law, onset_frames=5)
    assert [g.kind for g in calm.gestures] == ["happy"]
    assert calm.gestures[0].start == 124  # the fifth consecutive frame asking for it
    # an untrusted frame breaks the run, so the count starts again after it
    trusted = face.copy()
    trusted[122] = False
    late = schedule_reactions(level, face, FPS, seed_law, trusted=trusted, onset_frames=5)
    assert late.gestures[0].start == 127
    with pytest.raises(ConfigError):
        schedule_reactions(level, face, FPS, seed_law, onset_frames=0)


def test_a_shallow_excursion_must_last_until_its_evidence_reaches_the_bound():
    """``onset_evidence``: the excess beyond the band summed over the run must reach the bound.
    A level one beyond the band starts its gesture after the onset run as before; 0.2 beyond
    needs 0.25 / 0.2 = 1.25 s; a shallow bout shorter than that starts none; an untrusted frame
    or a return into the band starts the sum again."""
    face = np.ones(300, bool)
    deep = np.full(300, 3.0)
    deep[100:] = 4.5                                   # 1.0 above the band: 0.04 a frame
    g = schedule_reactions(deep, face, FPS, seed_law, onset_frames=5, onset_evidence=0.25,
                           band=BAND).gestures
    assert [(x.kind, x.start) for x in g[:1]] == [("happy", 106)]  # 7 frames to 0.28 >= 0.25
    shallow = np.full(300, 3.0)
    shallow[50:70] = 3.7                               # 0.8 s at 0.2 above: 0.16 level-s
    shallow[100:] = 2.3                                # sustained, 0.2 below
    plain = schedule_reactions(shallow, face, FPS, seed_law, onset_frames=5).gestures
    assert [x.kind for x in plain][:2] == ["happy", "sad"]
    sure = schedule_reactions(shallow, face, FPS, seed_law, onset_frames=5, onset_evidence=0.25,
                              band=BAND).gestures
    assert [(x.kind, x.start) for x in sure][:1] == [("sad", 100 + 31)]  # no happy; 32 x 0.008
    trusted = face.copy()
    trusted[120] = False                               # the sum starts again after it
    late = schedule_reactions(shallow, face, FPS, seed_law, trusted=trusted, onset_frames=5,
                              onset_evidence=0.25, band=BAND).gestures
    assert late[0].start == 121 + 31
    with pytest.raises(ConfigError, match="band"):
        schedule_reactions(deep, face, FPS, seed_law, onset_evidence=0.25)
    with pytest.raises(ConfigError):
        schedule_reactions(deep, face, FPS, seed_law, onset_evidence=-1.0, band=BAND)


def test_kalman_follows_a_real_step_after_gating():
    raw = np.r_[np.full(50, 3.0), np.full(50, 4.5)]
    out = kalman_level(raw, FPS)
    # a sustained change is accepted after a few gated frames and followed within ~1 s
    assert out[49] == pytest.approx(3.0)
    assert abs(out[99] - 4.5) < 0.1
    assert np.argmax(out > 4.0) - 50 < 25


def test_nan_frames_hold_the_level():
    raw = np.r_[np.linspace(3.0, 4.0, 50), np.full(30, np.nan), np.full(20, 4.0)]
    for out in (kalman_level(raw, FPS), exponential_level(raw, FPS)):
        hold = out[50:80]
        assert np.isfinite(hold).all()
        assert np.ptp(hold) < 1e-9  # held, no trend extrapolated across the gap
    lead = np.r_[np.full(5, np.nan), np.full(5, 3.2)]
    assert np.isnan(kalman_level(lead, FPS)[:5]).all()


def test_smoothing_rejects_bad_options():
    with pytest.raises(ConfigError, match="smoothing must be"):
        smooth_level(np.ones(5), FPS, ReactSettings(smoothing="median"))
    with pytest.raises(ConfigError):
        exponential_level(np.ones(5), FPS, tau=0)
    with pytest.raises(InputError):
        kalman_level(np.array([3.0, np.inf]), FPS)


# ---------------------------------------------------------------------------------- scheduler


@pytest.mark.parametrize("level,kind,duration", [(1.0, "sad", 8.0), (2.0, "sad", 8.0 - 4.0 / 1.5),
                                                 (5.0, "happy", 4.0), (4.25, "happy", 6.0)])
def test_schedule_duration_follows_the_level_law(level, kind, duration):
    n = int(20 * FPS)
    lv = np.r_[np.full(10, 3.0), np.full(n - 10, level)]
    s = schedule_reactions(lv, np.ones(n, bool), FPS, seed_law)
    g = s.gestures[0]
    assert (g.kind, g.start) == (kind, 10)
    assert g.duration == pytest.approx(duration)
    # the gesture occupies duration*fps frames of clock, then the next is decided at its end
    assert g.stop - g.start == int(np.ceil(duration * FPS - 1e-6))
    assert s.gestures[1].start == g.stop and s.gestures[1].kind == kind
    assert (s.gesture[:10] == -1).all() and np.isnan(s.clock[:10]).all()
    assert s.clock[10] == 0 and np.allclose(np.diff(s.clock[10:g.stop]), 1 / FPS)


def test_schedule_decides_next_at_the_end_and_rests_in_band():
    n = 400
    lv = np.full(n, 3.0)
    lv[20:60] = 4.9   # starts a happy gesture (about 4.1 s), then the level falls back
    s = schedule_reactions(lv, np.ones(n, bool), FPS, seed_law)
    assert len(s.gestures) == 1
    g = s.gestures[0]
    assert g.kind == "happy" and g.level == pytest.approx(4.9)
    assert (s.gesture[g.start:g.stop] == 0).all()  # plays to its end despite the level change
    assert (s.gesture[g.stop:] == -1).all()        # level back in the band: rest
    lv[g.stop:] = 1.0                              # ... or the other gesture at once
    s2 = schedule_reactions(lv, np.ones(n, bool), FPS, seed_law)
    assert s2.gestures[1].kind == "sad" and s2.gestures[1].start == g.stop
    assert s2.gestures[1].duration == pytest.approx(8.0)


def test_schedule_holds_on_no_face_frames():
    n = 300
    lv = np.full(n, 1.0)
    face = np.ones(n, bool)
    face[50:90] = False
    s = schedule_reactions(lv, face, FPS, seed_law)
    g = s.gestures[0]
    assert g.start == 0
    assert s.hold[50:90].all() and not s.hold[:50].any()
    assert np.ptp(s.clock[49:90]) == 0   # the clock stops: the pose is held
    assert s.clock[90] == pytest.approx(s.clock[49] + 1 / FPS)
    # 8 s of gesture clock take 8 s + the 40 held frames of wall time
    assert g.stop - g.start == 200 + 40
    # no gesture starts without a face
    s3 = schedule_reactions(lv, np.zeros(n, bool), FPS, seed_law)
    assert s3.gestures == [] and s3.hold.all()
    # unfinished at the end of the video
    s4 = schedule_reactions(lv[:100], face[:100], FPS, seed_law)
    assert s4.gestures[-1].completed is False and s4.gestures[-1].stop == 100


# ------------------------------------------------------------------------------------- frames


def _write_video(path: Path, n: int, size=(64, 48), fourcc="mp4v", fps=FPS) -> None:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, size)
    assert w.isOpened()
    for i in range(n):
        img = np.full((size[1], size[0], 3), (i * 10) % 255, np.uint8)
        w.write(img)
    w.release()


@pytest.mark.parametrize("suffix,fourcc", [(".mp4", "mp4v"), (".avi", "MJPG")])
def test_frames_from_a_video(tmp_path, suffix, fourcc):
    p = tmp_path / f"clip{suffix}"
    _write_video(p, 12, fourcc=fourcc, fps=12.5)
    info = probe_video(p)
    assert (info.kind, info.width, info.height) == ("video", 64, 48)
    assert info.fps == pytest.approx(12.5)
    frames = list(iter_frames(p))
    assert len(frames) == 12
    assert frames[3].time == pytest.approx(3 / 12.5)
    assert frames[0].image.shape == (48, 64, 3) and frames[0].image.dtype == np.uint8
    assert len(list(iter_frames(p, max_frames=5))) == 5


def test_frames_from_a_folder_in_natural_order(tmp_path):
    for i in (0, 1, 2, 10):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), np.full((20, 30), i * 20, np.uint8))
    (tmp_path / "notes.txt").write_text("not a frame")
    frames = list(iter_frames(tmp_path, folder_fps=10))
    assert [int(f.image[0, 0, 0]) for f in frames] == [0, 20, 40, 200]  # f10 last, not after f1
    assert frames[3].time == pytest.approx(0.3) and frames[0].image.shape == (20, 30, 3)


def test_bad_frame_sources(tmp_path):
    fake = tmp_path / "fake.mp4"
    fake.write_text("this is not a video\n")
    with pytest.raises(InputError, match="fake.mp4"):
        probe_video(fake)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="no image files"):
        list(iter_frames(empty))
    with pytest.raises(InputError, match="no such"):
        probe_video(tmp_path / "missing.mp4")
    (empty / "a.png").write_bytes(b"garbage")
    with pytest.raises(InputError, match="a.png"):
        probe_video(empty)
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    cv2.imwrite(str(mixed / "1.png"), np.zeros((10, 10), np.uint8))
    cv2.imwrite(str(mixed / "2.png"), np.zeros((12, 10), np.uint8))
    with pytest.raises(InputError, match="differs"):
        list(iter_frames(mixed))


def test_reading_ahead_gives_the_same_frames_and_errors_and_stops_its_thread(tmp_path):
    """iter_frames(read_ahead=N) decodes in a background thread: the same frames in the same
    order, the same error at the same frame, and a loop left early joins the thread."""
    import threading

    p = tmp_path / "clip.avi"
    _write_video(p, 12, fourcc="MJPG", fps=12.5)
    before = threading.active_count()
    plain = [f.image for f in iter_frames(p)]
    ahead = list(iter_frames(p, read_ahead=3))
    assert [f.index for f in ahead] == list(range(12))
    assert all(np.array_equal(a.image, b) for a, b in zip(ahead, plain))
    assert len(list(iter_frames(p, max_frames=5, read_ahead=2))) == 5
    for fr in iter_frames(p, read_ahead=2):
        if fr.index == 1:
            break
    assert threading.active_count() == before  # closed on break: decoder joined, capture freed
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    for i, h in enumerate((10, 10, 12)):
        cv2.imwrite(str(mixed / f"{i}.png"), np.full((h, 10), i, np.uint8))
    seen = []
    with pytest.raises(InputError, match="2.png.*differs"):
        for fr in iter_frames(mixed, read_ahead=4):
            seen.append(int(fr.image[0, 0, 0]))
    assert seen == [0, 1] and threading.active_count() == before
    (mixed / "2.png").write_bytes(b"garbage")
    with pytest.raises(InputError, match="2.png: not a decodable image"):
        list(iter_frames(mixed, read_ahead=4))


# ----------------------------------------------------------------------------- drawing, files


def test_stick_figure_follows_the_manual_conventions():
    down = arm_points(np.radians([90, 0, 0, 0]), "left")
    assert np.allclose(down[2] - down[0], [0, 0, -(0.111 + 0.171)], atol=1e-12)
    fwd = arm_points(np.zeros(4), "right")
    assert np.allclose(fwd[2] - fwd[0], [0.282, 0, 0], atol=1e-12)
    out_l = arm_points(np.radians([90, 90, 0, 0]), "left")
    out_r = arm_points(np.radians([90, -90, 0, 0]), "right")
    assert out_l[2, 1] > 0.3 and out_r[2, 1] < -0.3  # abduction is outward on both sides
    bent = arm_points(np.radians([90, 0, 0, -90]), "left")
    assert bent[2, 0] == pytest.approx(0.171) and bent[1, 2] == pytest.approx(bent[2, 2])
    fig = stick_figure(np.radians([90, 0, 0, 0]), np.radians([90, 0, 0, 0]))
    assert fig["left"][0, 0] > 0 > fig["right"][0, 0]  # robot's left drawn on the image right


def test_annotated_frame_and_sink(tmp_path):
    img = np.zeros((100, 120, 3), np.uint8)
    lm = np.random.default_rng(0).uniform(20, 80, (68, 2))
    kw = dict(box=np.array([20, 20, 60, 60.0]), raw=4.2, smoothed=4.0, band=BAND, gesture="happy",
              clock=1.0, duration=5.0, hold=False, q_left=np.zeros(4), q_right=np.zeros(4),
              head=None, servos=np.linspace(0, 255, 7), time_s=0.0)
    a = annotate_frame(img, landmarks=lm, **kw)
    assert a.shape[0] >= 480 and a.shape[1] > 120 * 3
    assert (img == 0).all()  # input untouched
    b = annotate_frame(img, landmarks=None, **{**kw, "hold": True, "servos": None})
    assert a.shape == b.shape and not np.array_equal(a, b)
    hist = np.r_[np.linspace(2, 4, 100), np.full(20, np.nan), np.full(30, 4.0)]
    c = annotate_frame(np.zeros((300, 400, 3), np.uint8), landmarks=lm, **kw, history=hist)
    d = annotate_frame(np.zeros((300, 400, 3), np.uint8), landmarks=lm, **kw)
    assert c.shape == d.shape and not np.array_equal(c, d)  # the sparkline is drawn
    u = annotate_frame(img, landmarks=lm, **kw, trusted=False)
    assert u.shape == a.shape and not np.array_equal(u, a)  # an untrusted reading is marked
    out = tmp_path / "a.mp4"
    with VideoSink(out, FPS) as sink:
        for _ in range(3):
            sink.write(a)
        assert sink.partial.exists() and not out.exists()  # never looks complete early
        sink.close()
    assert out.exists() and not sink.partial.exists()
    assert len(list(iter_frames(out))) == 3
    with pytest.raises(RuntimeError):
        with VideoSink(tmp_path / "b.mp4", FPS) as sink:
            sink.write(a)
            raise RuntimeError("interrupted")
    assert not (tmp_path / "b.mp4").exists() and not sink.partial.exists()
    # encoded in a background thread: the same file; an interruption still leaves none
    frames = [annotate_frame(img, landmarks=lm, **{**kw, "smoothed": 1.0 + k / 3}) for k in range(9)]
    for name, q in (("sync.mp4", 0), ("queued.mp4", 2)):
        with VideoSink(tmp_path / name, FPS, queue_frames=q) as sink:
            for f in frames:
                sink.write(f)
            sink.close()
    assert (tmp_path / "sync.mp4").read_bytes() == (tmp_path / "queued.mp4").read_bytes()
    with pytest.raises(RuntimeError):
        with VideoSink(tmp_path / "c.mp4", FPS, queue_frames=2) as sink:
            for f in frames:
                sink.write(f)
            raise RuntimeError("interrupted")
    assert not (tmp_path / "c.mp4").exists() and not sink.partial.exists()


def test_level_png_and_csv(tmp_path):
    t = np.arange(100) / FPS
    raw = np.r_[np.full(30, 3.0), np.full(70, 1.5)]
    raw[60:65] = np.nan
    sm = kalman_level(raw, FPS)
    s = schedule_reactions(sm, np.isfinite(raw), FPS, seed_law)
    png = plot_level(tmp_path / "level.png", t, raw, sm, s, BAND, truth=raw, title="x")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    p = write_frames_csv(tmp_path / "frames.csv", {"frame": np.arange(100), "raw": raw,
                                                   "face": np.isfinite(raw)})
    rows = list(csv.reader(p.open()))
    assert rows[0] == ["frame", "raw", "face"] and len(rows) == 101
    assert rows[61] == ["60", "", "0"] and rows[1] == ["0", "3", "1"]


# ------------------------------------------------------------------------------ the CLI, e2e

from click.testing import CliRunner  # noqa: E402

from emoreact.cli.main import cli  # noqa: E402


def _run(args):
    res = CliRunner().invoke(cli, args)
    return res.exit_code, res.stdout, res.stderr


def _one_line_error(result, *needles):
    code, _, err = result
    assert code == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("emoreact: error: "), err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], lines[0]


def test_cli_bad_video_inputs(tmp_path):
    fake = tmp_path / "fake.mp4"
    fake.write_text("not a video at all\n")
    _one_line_error(_run(["--out", str(tmp_path), "react", str(fake)]), "fake.mp4",
                    "not a video")
    empty = tmp_path / "frames"
    empty.mkdir()
    _one_line_error(_run(["--out", str(tmp_path), "react", str(empty)]), "no image files")
    _one_line_error(_run(["--out", str(tmp_path), "react", str(tmp_path / "nope.avi")]),
                    "no such video")
    _one_line_error(_run(["--out", str(tmp_path), "react", str(fake), "--max-frames", "-1"]),
                    "--max-frames")


def test_cli_missing_model_names_the_command(tmp_path):
    clip = tmp_path / "clip.mp4"
    _write_video(clip, 3)
    _one_line_error(_run(["--out", str(tmp_path / "empty_out"), "react", str(clip),
                          "--aam", str(tmp_path / "nope.h5")]), "nope.h5", "emoreact fit-aam")
    _one_line_error(_run(["--out", str(tmp_path / "empty_out"), "react", str(clip),
                          "--model", str(tmp_path / "nope.h5")]), "nope.h5", "emoreact train")
    assert not (tmp_path / "empty_out" / "react").exists()


MODEL_FILES = ("aam.h5", "model.h5", "trajectories.h5", "xinren_fk.h5")


@pytest.fixture(scope="module")
def tiny_models(tiny_model_set, tmp_path_factory):
    """The tiny model set (conftest.py) in a folder of this module's own, plus a 4-s synthetic
    video."""
    from conftest import run_stage

    out = tmp_path_factory.mktemp("react_models")
    shutil.copytree(tiny_model_set, out, dirs_exist_ok=True)
    run_stage(out, "prepare", "video", out / "clip.mp4", "--schedule", "0:3,0.8:1.2,2:3,3:4.8,4:3",
              "--width", "160", "--height", "120")
    return out


def test_cli_wrong_schema_and_no_face(tiny_models, tmp_path):
    clip = tiny_models / "clip.mp4"
    _one_line_error(_run(["--out", str(tiny_models), "react", str(clip), "--aam",
                          str(tiny_models / "model.h5")]), "model.h5", "emoreact.aam")
    blank = tmp_path / "blank.avi"
    _write_video(blank, 8, size=(96, 72), fourcc="MJPG")  # flat grey frames: no face anywhere
    _one_line_error(_run(["--out", str(tiny_models), "react", str(blank)]), "no face")
    assert not (tiny_models / "react" / "blank" / "reaction.h5").exists()


def test_cli_react_end_to_end(tiny_models):
    from emoreact.pipeline.artefacts import read_artefact

    clip = tiny_models / "clip.mp4"
    code, out, err = _run(["--out", str(tiny_models), "react", str(clip), "--aam", str(tiny_models / "aam.h5")])
    assert code == 0, err
    assert "MAE vs truth" in out and "frames/s" in out
    folder = tiny_models / "react" / "clip"
    art = read_artefact(folder / "reaction.h5", "emoreact.reaction")
    n = art.attrs["n_frames"]
    truth = read_artefact(tiny_models / "clip.h5", "emoreact.video_truth", None)
    assert n == truth["level"].shape[0] > 50
    assert art["landmarks"].shape == (n, 68, 2) and art["box"].shape == (n, 4)
    # tracked landmarks on the synthetic face, against its exact truth
    from emoreact.pipeline.aam import nme

    assert np.median(nme(art["landmarks"].astype(np.float64),
                         truth["landmarks"].astype(np.float64))) < 0.1
    assert art["face_found"].mean() > 0.9
    for name in ("time", "residual", "raw_level", "smoothed_level", "schedule/gesture",
                 "schedule/clock", "schedule/hold"):
        assert art[name].shape == (n,), name
    nv = art["hoap3/q"].shape[1]
    assert art["hoap3/tau"].shape == (n, nv) and art["xinren/servos"].shape == (n, 7)
    assert ((art["xinren/servos"] >= 0) & (art["xinren/servos"] <= 255)).all()
    G = art.attrs["n_gestures"]
    assert G >= 1 and art["gestures/ok"].shape == (G,) and art["gestures/peak_torque"].shape == (G, nv)
    assert set(art["gestures/kind"]) <= {"sad", "happy"}
    # the plan index follows the schedule: every gesture frame lies in its [start, stop)
    g = art["schedule/gesture"]
    for i in range(G):
        idx = np.flatnonzero(g == i)
        assert idx.min() == art["gestures/start"][i] and idx.max() < art["gestures/stop"][i]
    # the smoothed level follows the synthetic truth
    assert art.attrs["truth_mae_smoothed"] < 0.8
    # identity normalisation: the default model reads the face relative to its median features
    # over the video's face frames, and the artefact says which baseline was used
    from emoreact.pipeline.aam import FEATURE_NAMES
    from emoreact.pipeline.emotion import load_emotion_model, person_baseline

    assert art.attrs["subject_baseline"] == load_emotion_model(tiny_models / "model.h5").baseline
    if art.attrs["subject_baseline"] == "median":
        found = art["face_found"]
        assert art.attrs["baseline_rows"] == found.sum() and art.attrs["baseline_frames"] == 0
        assert art.attrs["baseline_estimator"] == "mode"
        np.testing.assert_allclose([art.attrs["baseline"][k] for k in FEATURE_NAMES],
                                   person_baseline(art["features"][found], "mode"), rtol=1e-5)
    assert art.attrs["xinren_G_S"] > 0 and 0 <= art.attrs["xinren_G_D"] <= 100
    # out-of-range gating: the stored novelty is max |z| of the network's own standardised inputs
    found = art["face_found"]
    net = load_emotion_model(tiny_models / "model.h5")
    base = (None if art.attrs["subject_baseline"] == "none" else
            np.array([art.attrs["baseline"][k] for k in FEATURE_NAMES]))
    z = net.standardised(art["features"][found], FEATURE_NAMES, baseline=base)
    assert art["novelty"].dtype == np.float32 and art["trusted"].shape == (n,)
    np.testing.assert_allclose(art["novelty"][found], np.abs(z).max(axis=1), rtol=1e-5)
    assert art.attrs["max_novelty"] > 0
    np.testing.assert_array_equal(art["trusted"],
                                  found & (art["novelty"] <= art.attrs["max_novelty"]))
    assert art.attrs["trusted_fraction"] == pytest.approx(art["trusted"].sum() / found.sum())
    assert art.attrs["trusted_fraction"] > 0.9  # synthetic faces are in the training range
    assert "trusted" in out
    rows = list(csv.reader((folder / "frames.csv").open()))
    assert len(rows) == n + 1 and "servo7" in rows[0] and "smoothed_level" in rows[0]
    assert "novelty" in rows[0] and "trusted" in rows[0]
    assert (folder / "level.png").read_bytes()[:4] == b"\x89PNG"
    video = list(iter_frames(folder / "annotated.mp4"))
    assert len(video) == n and video[0].image.shape[0] >= 480
    assert not list(folder.glob("*.partial*"))
    # unchanged inputs: skipped
    code, out, _ = _run(["--out", str(tiny_models), "react", str(clip), "--aam", str(tiny_models / "aam.h5")])
    assert code == 0 and "up to date" in out


def test_react_video_from_python_is_the_cli_run(tiny_models, tmp_path):
    """The library call the CLI wraps: the same models, settings and seed give the same
    reaction.h5, bit for bit (paths and timings excepted), and the summary line says so."""
    from emoreact.pipeline.artefacts import artefact_differences
    from emoreact.pipeline.react import ReactionModels, Reaction, react_video

    clip = tiny_models / "clip.mp4"
    code, _, err = _run(["--out", str(tiny_models), "react", str(clip), "--aam",
                         str(tiny_models / "aam.h5")])
    assert code == 0, err
    models = ReactionModels.load(out=tiny_models, aam=tiny_models / "aam.h5")
    assert {k: r.origin for k, r in models.files.items()} == {
        "aam": "given", "model": "run", "trajectories": "run", "fk": "run"}
    reaction = react_video(clip, models=models, settings=ReactSettings(), seed=0)
    written = reaction.write(tmp_path / "py")
    assert written == tmp_path / "py" / "reaction.h5"
    assert artefact_differences(tiny_models / "react" / "clip" / "reaction.h5", written) == []
    assert Reaction.is_current(tiny_models / "react" / "clip", reaction.info, models=models,
                               settings=ReactSettings(), seed=0)
    assert not Reaction.is_current(tiny_models / "react" / "clip", reaction.info, models=models,
                                   settings=ReactSettings(onset_s=0.4), seed=0)
    assert "MAE vs truth" in reaction.summary() and "aam given" in reaction.summary()
    # the face reading does not depend on the seed (only the simulated XIN-REN face draws)
    other = react_video(clip, models=models, settings=ReactSettings(annotate=False), seed=1)
    np.testing.assert_array_equal(other.perception.raw_level, reaction.perception.raw_level)


def test_schedule_with_the_libraries_law(tiny_models):
    """The scheduler driven by the HOAP-3 library's own law (gesture_for_level, §6.C)."""
    from emoreact.pipeline.hoap3 import gesture_for_level, load_library

    lib = load_library(tiny_models / "trajectories.h5")
    cfg = lib.settings
    n = int(12 * FPS)
    lv = np.r_[np.full(5, 3.0), np.full(n - 5, 1.0)]
    s = schedule_reactions(lv, np.ones(n, bool), FPS, lambda x: gesture_for_level(x, cfg))
    g = s.gestures[0]
    assert g.kind == "sad" and g.duration == pytest.approx(float(cfg.sad_duration[0]))
    lv[5:] = 5.0
    s = schedule_reactions(lv, np.ones(n, bool), FPS, lambda x: gesture_for_level(x, cfg))
    assert s.gestures[0].kind == "happy"
    assert s.gestures[0].duration == pytest.approx(float(cfg.happy_duration[1]))


def _clip_frames_and_truth(folder):
    from emoreact.pipeline.artefacts import read_artefact

    frames = [cv2.cvtColor(f.image, cv2.COLOR_BGR2GRAY) for f in iter_frames(folder / "clip.mp4")]
    truth = read_artefact(folder / "clip.h5", "emoreact.video_truth", None)
    return frames, np.asarray(truth["landmarks"], np.float64)


def test_guarded_tracker_follows_and_recovers(tiny_models):
    from emoreact.pipeline.aam import load_aam, nme
    from emoreact.pipeline.react import GuardedTracker

    aam = load_aam(tiny_models / "aam.h5")
    frames, truth = _clip_frames_and_truth(tiny_models)
    tr = GuardedTracker(aam, ReactSettings(redetect_every=0))
    fits = [tr.update(g) for g in frames[:40]]
    assert all(f is not None for f in fits)
    assert tr.detections < 5  # tracking, not detecting every frame
    err = nme(np.stack([f.landmarks for f in fits]).astype(np.float64), truth[:40])
    assert np.median(err) < 0.12
    # the face jumps by a third of the frame between two frames: the track must not follow a
    # stale fit; the detector takes over and the landmarks land on the moved face
    shift = frames[0].shape[1] // 3
    moved = np.roll(frames[40], shift, axis=1)
    moved[:, :shift] = int(np.median(frames[40]))
    before = tr.detections
    f = tr.update(moved)
    assert tr.detections > before
    if f is not None:  # found again: on the moved face
        assert nme(f.landmarks.astype(np.float64), truth[40] + [shift, 0]) < 0.2
    # a blank frame: no face, the track is dropped
    assert tr.update(np.full_like(frames[0], 128)) is None and tr.last is None


def test_guarded_tracker_re_anchors_in_a_window_around_its_face(tiny_models, monkeypatch):
    """While a face is tracked, a re-detection scans only a window around it (``search``), for
    faces of the sizes the checks allow: the whole frame only for the first detection."""
    from emoreact.pipeline.aam import _detect, load_aam, nme
    from emoreact.pipeline.react import GuardedTracker

    aam = load_aam(tiny_models / "aam.h5")
    frames, truth = _clip_frames_and_truth(tiny_models)
    calls, frame = [], [0]
    scan = _detect.detect_faces

    def spy(gray, **kw):
        calls.append((kw.get("window"), kw.get("max_side", 0.0), frame[0]))
        return scan(gray, **kw)

    monkeypatch.setattr(_detect, "detect_faces", spy)
    tr = GuardedTracker(aam, ReactSettings(redetect_every=5))
    fits = []
    for i, g in enumerate(frames[:30]):
        frame[0] = i
        fits.append(tr.update(g))
    assert all(f is not None for f in fits)
    assert calls[0] == (None, 0.0, 0) and len(calls) >= 5
    lo, hi = truth.min(axis=1), truth.max(axis=1)   # (n_frames, 2): the true face's extent
    for window, big, i in calls[1:]:
        # found in the window (no whole-frame scan after it), and the window holds the face
        assert window is not None and big > 0
        assert window[0] <= lo[i, 0] and window[1] <= lo[i, 1]
        assert hi[i, 0] <= window[2] and hi[i, 1] <= window[3]
    err = nme(np.stack([f.landmarks for f in fits]).astype(np.float64), truth[:30])
    assert np.median(err) < 0.12
    # search = 0: every re-detection scans the whole frame
    calls.clear()
    tr = GuardedTracker(aam, ReactSettings(redetect_every=5, search=0.0))
    for g in frames[:30]:
        tr.update(g)
    assert len(calls) >= 5 and all(c[:2] == (None, 0.0) for c in calls)


def test_absent_scan_searches_every_frame_then_one_in_every():
    from emoreact.pipeline.react import AbsentScan

    pace = AbsentScan(after=3, every=4)
    due = []
    for _ in range(12):            # no face anywhere
        due.append(pace.due())
        pace.seen(False)
    assert due == [True] * 3 + [True, False, False, False] * 2 + [True]
    assert pace.skipped == 6
    pace.seen(True)                # a face: every frame is searched again
    assert pace.due() and pace.misses == 0
    every = AbsentScan(after=0, every=1)
    for _ in range(20):
        assert every.due()
        every.seen(False)
    assert every.misses == 20 and every.skipped == 0


def test_absent_scan_runs_the_fallback_cascade_on_every_nth_eager_frame_only():
    """Without a track the model's fallback cascade runs on every ``every``-th of the first
    ``after`` frames without a face, and not once the scene is searched one frame in ``every``."""
    from emoreact.pipeline.aam import HaarDetector
    from emoreact.pipeline.react import AbsentScan

    det = HaarDetector(1.05, 4, 0.2, 40.0, fallback="haarcascade_frontalface_alt2")
    pace = AbsentScan(after=10, every=5)
    used = []
    for _ in range(30):
        if pace.due():
            used.append((pace.misses, pace.detector(det).fallback != ""))
        pace.seen(False)
    assert [m for m, fb in used if fb] == [0, 5]
    assert all(not fb for m, fb in used if m >= 10) and len(used) == 10 + 4
    pace.seen(True)
    assert pace.detector(det) == det
    assert AbsentScan(after=10, every=5).detector(det.primary) == det.primary   # none to add


def test_guarded_tracker_paces_its_search_of_an_empty_scene(tiny_models):
    """After ``absent_after`` frames without a face the whole-frame search runs on one frame in
    ``absent_scan_every``; the face is found again at most that many frames late, and with 1
    every frame is searched as before."""
    from emoreact.pipeline.aam import load_aam
    from emoreact.pipeline.react import GuardedTracker

    aam = load_aam(tiny_models / "aam.h5")
    frames, _ = _clip_frames_and_truth(tiny_models)
    blank = np.full_like(frames[0], int(np.median(frames[0])))
    for every, late in ((4, 3), (1, 0)):
        tr = GuardedTracker(aam, ReactSettings(absent_after=5, absent_scan_every=every))
        assert all(tr.update(blank) is None for _ in range(26))
        assert tr.detections == 5 + len(range(0, 21, every))
        # the face comes back on a frame that is not searched: found on the next one that is
        fits = [tr.update(g) for g in frames[:8]]
        first = next(i for i, f in enumerate(fits) if f is not None)
        assert first == late
        assert all(f is not None for f in fits[first:])     # tracked from there on
        assert tr.absent.misses == 0


def test_cli_react_holds_on_frames_without_a_face(tiny_models, tmp_path):
    from emoreact.pipeline.artefacts import read_artefact

    src = [f.image for f in iter_frames(tiny_models / "clip.mp4")]
    gap = slice(30, 45)
    h, w = src[0].shape[:2]
    clip = tmp_path / "gap.avi"
    wr = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (w, h))
    for i, img in enumerate(src):
        wr.write(np.full_like(img, 128) if gap.start <= i < gap.stop else img)
    wr.release()
    models = {"--aam": "aam.h5", "--model": "model.h5", "--trajectories": "trajectories.h5",
              "--fk": "xinren_fk.h5"}
    opts = [a for opt, name in models.items() for a in (opt, str(tiny_models / name))]
    code, _, err = _run(["--out", str(tmp_path), "react", str(clip), "--no-video", *opts])
    assert code == 0, err
    art = read_artefact(tmp_path / "react" / "gap" / "reaction.h5", "emoreact.reaction")
    found = art["face_found"]
    assert not found[gap].any() and found[:gap.start].mean() > 0.9
    assert (art["schedule/hold"] == ~found).all()
    held = np.flatnonzero(~found)
    assert np.abs(art["hoap3/qd"][held]).max() == 0  # HOAP-3 holds still
    q = art["hoap3/q"]
    assert np.abs(q[gap] - q[gap.start - 1]).max() < 1e-12
    sv = art["xinren/servos"]
    assert np.abs(sv[gap] - sv[gap.start - 1]).max() == 0  # XIN-REN holds its commands
    assert np.isnan(art["raw_level"][gap]).all() and np.isfinite(art["smoothed_level"][gap]).all()
    assert not (tmp_path / "react" / "gap" / "annotated.mp4").exists()
    # same inputs and seed: identical arrays
    code, _, err = _run(["--out", str(tmp_path), "react", str(clip), "--no-video", "--force",
                         *opts])
    assert code == 0, err
    again = read_artefact(tmp_path / "react" / "gap" / "reaction.h5", "emoreact.reaction")
    for name in ("landmarks", "smoothed_level", "hoap3/q", "hoap3/tau", "xinren/servos",
                 "xinren/robot"):
        np.testing.assert_array_equal(again[name], art[name], err_msg=name)


def test_cli_rejects_a_bad_neutral_band(tmp_path):
    clip = tmp_path / "clip.mp4"
    _write_video(clip, 3)
    _one_line_error(_run(["--out", str(tmp_path), "react", str(clip), "--neutral-band", "3.5",
                          "2.5"]), "neutral_band")


# ------------------------------------------------------------------- out-of-range gating


def _toy_model(baseline: str = "none"):
    """A 3-input network whose level is 3 + 2 tanh(z_0): feature 0 alone drives the level."""
    from emoreact.pipeline.emotion import EmotionModel
    from emoreact.pipeline.emotion._network import Architecture

    arch = Architecture(n_inputs=3, hidden=(1,), activation="tanh")
    w = np.zeros(arch.n_weights, dtype=np.float32)
    hid, out = arch.unpack(w)
    hid[0, 0] = 1.0
    out[0, 0] = 1.0
    return EmotionModel(arch=arch, weights=w, x_mean=np.array([0.0, 1.0, -2.0]),
                        x_std=np.array([1.0, 2.0, 0.5]), feature_names=["f0", "f1", "f2"],
                        baseline=baseline)


class _StillTracker:
    """Always 'fits' the same face; the per-frame features come from ``features_fn``."""

    detections = 0

    def update(self, gray):
        from types import SimpleNamespace

        return SimpleNamespace(landmarks=np.zeros((68, 2), np.float32), residual=0.1,
                               converged=True, iterations=3)

    def reset(self):
        pass


def _perceive_toy(feats, max_novelty):
    from emoreact.pipeline.react import Frame, perceive

    model = _toy_model()
    frames = [Frame(i, i / FPS, np.zeros((8, 8, 3), np.uint8)) for i in range(feats.shape[0])]
    return perceive(frames, _StillTracker(), model, lost_residual=0.9,
                    features_fn=lambda lm: (feats, ["f0", "f1", "f2"]),
                    max_novelty=max_novelty)


def test_standardised_is_what_predict_feeds_forward():
    from emoreact.pipeline.emotion._network import forward

    rng = np.random.default_rng(3)
    X = rng.normal(0, 1, (20, 3))
    X[4, 1] = np.nan
    for rule, base in (("none", None), ("median", np.array([0.5, -1.0, 2.0]))):
        m = _toy_model(rule)
        Z = m.standardised(X, ["f0", "f1", "f2"], baseline=base)
        rel = X - (0 if base is None else base)
        np.testing.assert_allclose(Z[~np.isnan(X).any(1)],
                                   ((rel - m.x_mean) / m.x_std)[~np.isnan(X).any(1)])
        assert np.isnan(Z[4]).all()
        ok = np.isfinite(Z).all(1)
        np.testing.assert_array_equal(m.predict(X, baseline=base)[ok],
                                      forward(m.arch, m.weights, Z[ok].astype(np.float32)))
    with pytest.raises(InputError):
        _toy_model().standardised(X, ["f0", "f2", "f1"])


def test_out_of_range_frames_are_untrusted_and_start_no_gesture():
    rng = np.random.default_rng(5)
    n = 150
    # in range: z within ~0.3 sd of the training mean (level ~3, neutral)
    feats = np.array([0.0, 1.0, -2.0]) + rng.normal(0, 0.05, (n, 3)) * [1.0, 2.0, 0.5]
    feats[60:80, 0] = 50.0  # one feature 50 training sd out: the network saturates at level 5
    gated = _perceive_toy(feats, 4.0)
    assert gated.novelty.dtype == np.float32
    np.testing.assert_allclose(gated.novelty[60:80], 50.0, rtol=1e-5)
    assert gated.novelty[:60].max() < 1.0
    assert not gated.trusted[60:80].any() and gated.trusted[:60].all() and gated.trusted[80:].all()
    assert gated.face_found.all()  # the face is there: only its reading is untrusted
    assert (gated.raw_level[60:80] > 4.9).all()  # the network's extrapolation is kept on record
    assert gated.trusted_fraction == pytest.approx(130 / 150)
    sm = smooth_level(gated.gated_level, FPS, ReactSettings())
    assert np.abs(sm - 3.0).max() < 0.3  # held through the untrusted stretch
    s = schedule_reactions(sm, gated.face_found, FPS, seed_law, trusted=gated.trusted)
    assert s.gestures == [] and not s.hold.any()
    # gating off: the same frames are trusted and the extrapolated level starts a happy gesture
    off = _perceive_toy(feats, 0.0)
    assert off.trusted.all()
    np.testing.assert_array_equal(off.novelty, gated.novelty)
    sm = smooth_level(off.gated_level, FPS, ReactSettings())
    s = schedule_reactions(sm, off.face_found, FPS, seed_law, trusted=off.trusted)
    assert s.gestures and s.gestures[0].kind == "happy" and 60 <= s.gestures[0].start < 80


def test_untrusted_frames_play_a_gesture_on_but_never_start_one():
    n = 400
    lv = np.full(n, 1.0)
    trusted = np.ones(n, bool)
    trusted[:10] = False
    trusted[100:400] = False
    s = schedule_reactions(lv, np.ones(n, bool), FPS, seed_law, trusted=trusted)
    assert len(s.gestures) == 1  # started on the first trusted frame, not again after its end
    g = s.gestures[0]
    assert g.start == 10 and g.stop == 10 + 200 and g.completed
    assert not s.hold.any()  # the face is there: the clock runs on untrusted frames
    assert (s.gesture[g.stop:] == -1).all()
    with pytest.raises(InputError, match="trusted"):
        schedule_reactions(lv, np.ones(n, bool), FPS, seed_law, trusted=trusted[:5])


class _ResidualTracker(_StillTracker):
    """The same face, with a given fit residual per frame."""

    def __init__(self, residuals):
        self.residuals, self.i = list(residuals), 0

    def update(self, gray):
        from types import SimpleNamespace

        r, self.i = self.residuals[self.i], self.i + 1
        return SimpleNamespace(landmarks=np.zeros((68, 2), np.float32), residual=float(r),
                               converged=True, iterations=3)


def test_a_fit_far_worse_than_the_faces_own_is_untrusted():
    """The occlusion gate: a hand over the mouth roughly doubles the fit residual, and the level
    read from points fitted to the hand is not the face's; the face stays found."""
    from emoreact.pipeline.react import Frame, fit_outliers, perceive

    n = 100
    res = np.full(n, 0.30)
    res[::7] = 0.5              # ordinary spread (1.67 x the median) stays trusted
    res[40:50] = 0.75           # covered: 2.5 x
    res[70] = 0.95              # above lost_residual: no face at all
    feats = np.array([0.0, 1.0, -2.0]) + np.zeros((n, 3))
    frames = [Frame(i, i / FPS, np.zeros((8, 8, 3), np.uint8)) for i in range(n)]

    def run(ratio, **kw):
        return perceive(frames, _ResidualTracker(res), _toy_model(), lost_residual=0.9,
                        features_fn=lambda lm: (feats, ["f0", "f1", "f2"]),
                        max_residual_ratio=ratio, **kw)

    p = run(2.0)
    assert p.residual_median == pytest.approx(0.30) and p.max_residual_ratio == 2.0
    assert p.face_found[40:50].all() and not p.trusted[40:50].any()
    assert not p.face_found[70] and not p.trusted[70]
    others = np.setdiff1d(np.arange(n), np.r_[40:50, 70])
    assert p.trusted[others].all()
    assert run(0.0).trusted[40:50].all()                  # gate off
    assert run(3.0).trusted[40:50].all()                  # 2.5 x passes a 3 x gate
    # causal: the median of the first N face frames, like the baseline
    causal = run(2.0, baseline_frames=5)
    assert causal.residual_median == pytest.approx(np.median(res[:5]))
    # the person's neutral leaves the covered frames out (their points sit on the hand)
    from emoreact.pipeline.emotion import person_baseline

    moved = feats + np.random.default_rng(1).normal(0, 0.1, (n, 3))
    moved[40:50] += 5.0
    pm = perceive(frames, _ResidualTracker(res), _toy_model("median"), lost_residual=0.9,
                  features_fn=lambda lm: (moved, ["f0", "f1", "f2"]), max_residual_ratio=2.0)
    np.testing.assert_allclose(pm.baseline, person_baseline(moved[others].astype(np.float32), "mode"))
    assert pm.baseline_rows == others.size
    # the function itself
    ff = np.ones(4, bool)
    np.testing.assert_array_equal(fit_outliers(np.array([1.0, 2.1, np.nan, 3.0]), ff, 2.0, 1.0),
                                  [False, True, False, True])
    assert not fit_outliers(np.array([5.0]), np.array([False]), 2.0, 1.0).any()
    assert not fit_outliers(np.array([5.0]), np.array([True]), 2.0, float("nan")).any()
    with pytest.raises(ConfigError, match="max_residual_ratio"):
        ReactSettings(max_residual_ratio=-1.0).validate()


def test_a_fit_many_robust_sd_above_the_faces_own_is_untrusted():
    """The occlusion gate's outlier test: a model that has not met the person fits them worse
    but steadily, and a hand then raises the residual far above its spread though well under
    twice its median; the ratio test alone misses it, the robust-sd test does not."""
    from emoreact.pipeline.react import Frame, fit_outliers, perceive
    from emoreact.pipeline.react._run import SPREAD_FLOOR, residual_spread

    n = 100
    rng = np.random.default_rng(2)
    res = 0.59 + rng.normal(0, 0.02, n)           # a steady, high residual
    res[40:50] = 0.80                             # covered: 1.36 x, ~10 sd
    feats = np.zeros((n, 3))
    frames = [Frame(i, i / FPS, np.zeros((8, 8, 3), np.uint8)) for i in range(n)]

    def run(**kw):
        return perceive(frames, _ResidualTracker(res), _toy_model(), lost_residual=0.9,
                        features_fn=lambda lm: (feats, ["f0", "f1", "f2"]),
                        max_residual_ratio=2.0, **kw)

    assert run().trusted[40:50].all()                              # the ratio test alone
    p = run(max_residual_z=6.0)
    assert not p.trusted[40:50].any() and p.max_residual_z == 6.0
    others = np.setdiff1d(np.arange(n), np.r_[40:50])
    assert p.trusted[others].mean() > 0.97                         # ordinary frames stay
    spread = 1.4826 * np.median(np.abs(res - np.median(res)))
    assert p.residual_spread == pytest.approx(spread, rel=1e-5)
    assert 0.015 < p.residual_spread < 0.035
    # with baseline_frames the median is the first frames', the spread every face frame's
    first = run(max_residual_z=6.0, baseline_frames=20)
    assert first.residual_median == pytest.approx(np.median(res[:20]), rel=1e-6)
    assert first.residual_spread == pytest.approx(
        1.4826 * np.median(np.abs(res - first.residual_median)), rel=1e-5)
    # the function: the spread has a floor, so identical residuals do not gate a hair above them
    assert residual_spread(np.full(10, 0.5), 0.5) == pytest.approx(SPREAD_FLOOR * 0.5)
    ff = np.ones(3, bool)
    np.testing.assert_array_equal(
        fit_outliers(np.array([0.5, 0.55, 0.7]), ff, 0.0, 0.5, max_z=6.0, spread=0.02),
        [False, False, True])
    assert not fit_outliers(np.array([0.7]), ff[:1], 0.0, 0.5, max_z=0.0, spread=0.02).any()
    assert not fit_outliers(np.array([0.7]), ff[:1], 0.0, 0.5, max_z=6.0,
                            spread=float("nan")).any()
    with pytest.raises(ConfigError, match="max_residual_z"):
        ReactSettings(max_residual_z=-1.0).validate()


def test_guarded_tracker_retries_a_detection_whose_fits_all_fail(tiny_models, monkeypatch):
    """When no Haar box gives a plausible fit, the detection is fitted once more with the model's
    retry from shifted starts (``AAM.retry_shifts``) and taken if that fit is plausible; a model
    without retry shifts, or a box whose fit is plausible, never costs the retry."""
    from dataclasses import replace

    import emoreact.pipeline.react._track as T
    from emoreact.pipeline.aam import load_aam, nme
    from emoreact.pipeline.react import GuardedTracker

    aam = load_aam(tiny_models / "aam.h5")
    frames, truth = _clip_frames_and_truth(tiny_models)
    width = float(np.ptp(truth[0][:, 0]))
    real, calls, flag = T.fit_aam, [], {"converged": False}

    def caught_on_the_hair(model, img, init, *, mirror=None, retry=None, levels=None):
        calls.append(retry)
        r = real(model, img, init, mirror=mirror, retry=retry, levels=levels)
        # the single fits land half a face off (as one caught on the hair) and fail the quality
        # test; the retry does not
        return (replace(r, landmarks=r.landmarks + np.float32([0.5 * width, 0]), **flag)
                if retry == () else r)

    monkeypatch.setattr(T, "fit_aam", caught_on_the_hair)
    tr = GuardedTracker(aam, ReactSettings(redetect_every=0))
    assert tr.update(frames[0]) is None and tr.retries == 0 and None not in calls  # no retry shifts
    aam.meta["retry_shifts"] = [0.1]
    tr = GuardedTracker(aam, ReactSettings(redetect_every=0))
    calls.clear()
    f = tr.update(frames[0])
    assert f is not None and tr.retries == 1 and calls[-1] is None
    assert nme(f.landmarks.astype(np.float64), truth[0]) < 0.12
    # an implausible fit that passes the quality test is no failed start: not retried
    flag["converged"] = True
    tr = GuardedTracker(aam, ReactSettings(redetect_every=0))
    assert tr.update(frames[0]) is None and tr.retries == 0
    monkeypatch.setattr(T, "fit_aam", real)
    tr = GuardedTracker(aam, ReactSettings(redetect_every=0))
    assert tr.update(frames[0]) is not None and tr.retries == 0


def test_tracked_fits_run_the_finest_levels_only_when_asked(tiny_models):
    """``[react] track_levels``: a fit from the last frame's runs only the AAM's finest levels;
    a fit from a Haar box always runs them all (its start is a box template, far off); with
    ``track_refit`` a tracked fit whose residual is above that many times the track's median is
    fitted again with every level."""
    from emoreact.pipeline.aam import load_aam, nme
    from emoreact.pipeline.react import GuardedTracker

    aam = load_aam(tiny_models / "aam.h5")
    frames, truth = _clip_frames_and_truth(tiny_models)
    for levels, refit in ((1, 0.0), (0, 0.0), (1, 1e-3)):
        tr = GuardedTracker(aam, ReactSettings(redetect_every=0, track_levels=levels,
                                               track_refit=refit))
        fits = [tr.update(g) for g in frames[:20]]
        assert all(f is not None for f in fits)
        assert fits[0].level_iterations[0] > 0                      # from the detector's box
        coarse = [f.level_iterations[0] for f in fits[1:]]
        if not refit:
            assert (max(coarse) == 0) if levels == 1 else (min(coarse) > 0)
        # refit: every tracked fit is fitted again (the better of the two kept)
        assert tr.refits == (19 if refit else 0)
        err = nme(np.stack([f.landmarks for f in fits]).astype(np.float64), truth[:20])
        assert np.median(err) < 0.12


def test_tracked_fits_are_the_mirrored_pair_only_when_asked(tiny_models, monkeypatch):
    """``[react] track_mirror``: a fit from the last frame's is also fitted in the mirrored frame
    and the two averaged (fit_aam's ``mirror``); a fit from a Haar box or a refit never is."""
    from emoreact.pipeline import aam as aam_mod
    from emoreact.pipeline.react import GuardedTracker
    from emoreact.pipeline.react import _track

    model = aam_mod.load_aam(tiny_models / "aam.h5")
    frames, _ = _clip_frames_and_truth(tiny_models)
    real = _track.fit_aam
    for mirror in (False, True):
        calls = []

        def spy(m, image, init, **kw):
            calls.append((kw.get("levels"), kw.get("mirror")))
            return real(m, image, init, **kw)

        monkeypatch.setattr(_track, "fit_aam", spy)
        tr = GuardedTracker(model, ReactSettings(redetect_every=0, track_refit=0.0,
                                                 track_mirror=mirror))
        fits = [tr.update(g) for g in frames[:6]]
        assert all(f is not None for f in fits)
        tracked = [m for lv, m in calls if lv == 1]
        assert len(tracked) == 5 and set(tracked) == {mirror}
        assert all(m is False for lv, m in calls if lv != 1)   # detections: one fit
        if mirror:
            # the tracked fit is fit_aam's mirrored average from the same start
            last = fits[-2].landmarks.astype(np.float64)
            start = last + (last.mean(0) - fits[-3].landmarks.astype(np.float64).mean(0))
            part, off = _track.fit_crop(frames[5], start.astype(np.float32), factor=tr.crop,
                                        most=1.0)
            pair = real(model, part, start.astype(np.float32) - off.astype(np.float32),
                        mirror=True, retry=(), levels=1)
            assert np.allclose(fits[-1].landmarks, pair.landmarks + off, atol=1e-3)


def test_a_tracked_fit_starts_where_the_face_is_heading(tiny_models, monkeypatch):
    """``[react] track_predict``: a fit from the last frame's starts from the last fit moved on
    by the motion of its centroid since the fit before (constant velocity), but only when both
    followed the track (a fresh detection's offset is no motion); without it, from the last fit."""
    from emoreact.pipeline.aam import load_aam
    from emoreact.pipeline.react import GuardedTracker

    aam = load_aam(tiny_models / "aam.h5")
    frames, _ = _clip_frames_and_truth(tiny_models)
    step = 3
    moving = [np.roll(frames[0], k * step, axis=1) for k in range(8)]
    for predict in (True, False):
        tr = GuardedTracker(aam, ReactSettings(redetect_every=0, track_predict=predict,
                                               track_refit=0.0))
        starts, real = [], tr._fit

        def spy(gray, init, **kw):
            starts.append((np.array(init), kw.get("levels")))
            return real(gray, init, **kw)

        monkeypatch.setattr(tr, "_fit", spy)
        fits = []
        for g in moving:
            n = len(starts)
            fits.append(tr.update(g))
            assert fits[-1] is not None
            tracked = [s for s, lv in starts[n:] if lv == 1]
            k = len(fits) - 1
            if k == 0:
                assert not tracked                        # the first frame: from a Haar box
                continue
            assert len(tracked) == 1
            expect = fits[k - 1].landmarks.astype(np.float64)
            if predict and k >= 2:
                expect = expect + (fits[k - 1].landmarks.mean(axis=0)
                                   - fits[k - 2].landmarks.mean(axis=0))
            np.testing.assert_allclose(tracked[0], expect, atol=1e-3)
        motion = np.diff(np.stack([f.landmarks.mean(axis=0) for f in fits]), axis=0)
        assert np.abs(motion[1:, 0] - step).max() < 1.5           # it follows the moving face
