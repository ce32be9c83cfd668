"""The shipped models: where react takes each model from, react in an empty folder, and the
rebuild of ``datasets/models/`` (``make models``) being bit-identical to what is shipped."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from emoreact.pipeline.artefacts import artefact_differences, read_artefact, read_header, write_artefact
from emoreact.pipeline.errors import ArtefactError
from emoreact.pipeline.models import MODEL_KINDS, resolve_model, shipped_path

REAL = Path(__file__).resolve().parents[2] / "shared" / "faces" / "images"
def _fake_aam(path: Path, source: str) -> Path:
    write_artefact(path, "emoreact.aam", {"x": np.zeros(1)}, attrs={"meta": {"source": source}})
    return path


def test_every_model_is_shipped():
    for key, kind in MODEL_KINDS.items():
        p = shipped_path(key)
        assert p.is_file(), f"{p} missing: run `make models`"
        assert read_header(p, kind.schema)["schema"] == kind.schema
        assert p.stat().st_size < 10 * 2**20, f"{p}: over 10 MB"


def test_precedence_given_then_run_then_shipped(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    for key in MODEL_KINDS:
        assert resolve_model(key, out=out).origin == "shipped"
    # a run's own synthetic-built AAM is not the default for real videos; a real-built one is
    _fake_aam(out / "aam.h5", "synthetic")
    assert resolve_model("aam", out=out).origin == "shipped"
    _fake_aam(out / "aam.h5", "pts")
    r = resolve_model("aam", out=out)
    assert (r.origin, r.path) == ("run", out / "aam.h5")
    write_artefact(out / "model.h5", "emoreact.model", {"x": np.zeros(1)})
    assert resolve_model("model", out=out).origin == "run"
    given = _fake_aam(tmp_path / "mine.h5", "synthetic")
    assert resolve_model("aam", out=out, given=given).origin == "given"
    with pytest.raises(ArtefactError, match="nope.h5.*emoreact fit-aam"):
        resolve_model("aam", out=out, given=tmp_path / "nope.h5")


def test_react_in_an_empty_folder_uses_the_shipped_models(tmp_path):
    from click.testing import CliRunner

    from emoreact.cli.main import cli
    from emoreact.pipeline.faces import PrepareSettings, render_video

    clip = tmp_path / "clip.mp4"
    render_video(path=clip, settings=PrepareSettings(video_width=160, video_height=120,
                                                     video_schedule="0:3, 1:4.5, 2:3"),
                 rng=np.random.default_rng(0)).write()
    run = CliRunner().invoke(cli, ["--out", str(tmp_path / "empty"), "react", str(clip),
                                   "--no-video"], catch_exceptions=False)
    assert run.exit_code == 0, run.output
    assert "models: aam shipped, model shipped, trajectories shipped, fk shipped" in run.output
    art = read_artefact(tmp_path / "empty" / "react" / "clip" / "reaction.h5", "emoreact.reaction")
    assert art.attrs["model_origins"] == {k: "shipped" for k in MODEL_KINDS}
    assert art["face_found"].mean() > 0.9


def _behaviour_differences(key: str, a: Path, b: Path) -> list[str]:
    """What rebuilt model ``a`` does differently from shipped model ``b``, beyond what another
    CPU's rounding moves. Each model is run on fixed inputs through the call react makes of it:
    the AAM fits 24 of the real faces (every 6th, from their points' box), the network reads 512
    random feature rows, the FK models predict 256 servo vectors; the gesture library's arrays
    are compared to 1e-8 relative. Measured between an AVX-512 build and an AVX2 rebuild: AAM
    points 4e-4 IOD apart at most, levels 1.2e-6, FK 0.03 px (the backprop model; the others
    1e-13), gestures 1e-12 relative; the thresholds are 10-30 times that."""
    out: list[str] = []
    if key == "aam":
        import cv2

        from emoreact.pipeline import aam as A
        from emoreact.pipeline.importers import read_pts

        ma, mb = A.load_aam(a), A.load_aam(b)
        images = sorted(p for p in REAL.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png"))
        worst = 0.0
        for p in images[::6]:
            grey = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
            pts = read_pts(p.with_suffix(".pts"))
            box = np.r_[pts.min(0), np.ptp(pts, axis=0)]
            fa = A.fit_aam(ma, grey, A.init_shape_from_box(ma, box)).landmarks
            fb = A.fit_aam(mb, grey, A.init_shape_from_box(mb, box)).landmarks
            iod = np.linalg.norm(pts[36] - pts[45])
            worst = max(worst, float(np.linalg.norm(fa - fb, axis=1).max() / iod))
        if worst > 5e-3:
            out.append(f"AAM fits {worst:.2g} IOD apart")
    elif key == "model":
        from emoreact.pipeline.emotion import load_emotion_model

        na, nb = load_emotion_model(a), load_emotion_model(b)
        X = nb.x_mean + nb.x_std * np.random.default_rng(0).standard_normal((512, nb.x_mean.size))
        d = float(np.abs(na.predict(X, nb.feature_names) - nb.predict(X, nb.feature_names)).max())
        if d > 1e-3:
            out.append(f"levels {d:.2g} apart")
    elif key == "fk":
        from emoreact.pipeline.xinren._study import load_fk

        for kind in ("energy", "linear", "bp", "cubic"):
            fa, fb = load_fk(a, kind), load_fk(b, kind)
            rng = np.random.default_rng(0)
            c = fb.c0 + rng.uniform(-1, 1, (256, 7)) * np.maximum(0.3 * np.abs(fb.c0), 1.0)
            d = float(np.abs(fa.predict(c) - fb.predict(c)).max())
            if d > 1.0 if kind == "bp" else d > 1e-3:
                out.append(f"FK {kind} predictions {d:.2g} px apart")
    else:
        ra, rb = read_artefact(a, None, None), read_artefact(b, None, None)
        for name in ra.arrays:
            x, y = np.asarray(ra[name]), np.asarray(rb[name])
            if x.dtype.kind == "f" and not np.allclose(x, y, rtol=1e-8, atol=1e-10, equal_nan=True):
                out.append(f"array {name} beyond 1e-8")
    return out


def _compare(key: str, a: Path, b: Path) -> None:
    """Every array bit for bit and every attribute, apart from the volatile fields named in one
    place (:data:`emoreact.pipeline.artefacts.VOLATILE_ATTRS` / ``VOLATILE_ARRAYS``: the time of
    writing, the inputs' paths and hashes, the checkout's location, wall-clock measurements).

    On a machine whose CPU rounds floating-point sums otherwise than the one that built the
    shipped files (numpy, OpenBLAS and OpenCV choose SIMD kernels by CPU), the float content may
    differ: then everything else must still be identical and the model must do the same work
    (:func:`_behaviour_differences`)."""
    if artefact_differences(a, b) == []:
        return
    assert artefact_differences(a, b, floats=False) == [], f"{a.name} differs from the shipped file"
    assert _behaviour_differences(key, a, b) == [], f"{a.name} works differently from the shipped file"


@pytest.mark.slow
@pytest.mark.skipif(not REAL.is_dir(), reason="../shared/faces is not beside the repository")
def test_make_models_rebuilds_the_shipped_files_bit_for_bit(tmp_path):
    from emoreact.cli.models import build_shipped_models

    written = build_shipped_models(faces=REAL, dest=tmp_path / "models", workdir=tmp_path)
    assert len(written) == len(MODEL_KINDS)
    for p in written:
        key = next(k for k, v in MODEL_KINDS.items() if v.shipped_file == p.name)
        _compare(key, p, shipped_path(key))


def test_a_rebuild_on_another_cpu_must_still_do_the_same_work(tmp_path):
    """The rebuild check's second tier, on a gesture library (fast to make): last-bit float
    differences pass; a changed integer, string or shape, or a float beyond rounding, fails."""
    from emoreact.pipeline.artefacts import write_artefact as w

    q = np.linspace(0.0, 1.0, 12).reshape(3, 4)
    base = w(tmp_path / "a.h5", "emoreact.trajectories", {"q": q, "n": np.arange(3)},
             attrs={"meta": {"peak": 0.5, "kind": "happy"}})
    near = w(tmp_path / "b.h5", "emoreact.trajectories", {"q": q * (1 + 1e-15), "n": np.arange(3)},
             attrs={"meta": {"peak": 0.5 + 1e-16, "kind": "happy"}})
    assert artefact_differences(near, base) != []            # not bit for bit ...
    _compare("trajectories", near, base)                     # ... but the same work
    far = w(tmp_path / "c.h5", "emoreact.trajectories", {"q": q + 1e-3, "n": np.arange(3)},
            attrs={"meta": {"peak": 0.5, "kind": "happy"}})
    with pytest.raises(AssertionError, match="works differently"):
        _compare("trajectories", far, base)
    other = w(tmp_path / "d.h5", "emoreact.trajectories", {"q": q, "n": np.arange(1, 4)},
              attrs={"meta": {"peak": 0.5, "kind": "sad"}})
    with pytest.raises(AssertionError, match="differs from the shipped file"):
        _compare("trajectories", other, base)
