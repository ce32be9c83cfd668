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


def _compare(a: Path, b: Path) -> None:
    """Every array bit for bit and every attribute, apart from the volatile fields named in one
    place (:data:`emoreact.pipeline.artefacts.VOLATILE_ATTRS` / ``VOLATILE_ARRAYS``: the time of
    writing, the inputs' paths and hashes, the checkout's location, wall-clock measurements)."""
    assert artefact_differences(a, b) == [], f"{a.name} differs from the shipped file"


@pytest.mark.slow
@pytest.mark.skipif(not REAL.is_dir(), reason="../shared/faces is not beside the repository")
def test_make_models_rebuilds_the_shipped_files_bit_for_bit(tmp_path):
    from emoreact.cli.models import build_shipped_models

    written = build_shipped_models(faces=REAL, dest=tmp_path / "models", workdir=tmp_path)
    assert len(written) == len(MODEL_KINDS)
    for p in written:
        _compare(p, shipped_path(next(k for k, v in MODEL_KINDS.items() if v.shipped_file == p.name)))
