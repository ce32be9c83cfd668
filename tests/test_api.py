"""The public Python API (``import emoreact``): the README's example runs as written."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import emoreact

README = Path(__file__).resolve().parent.parent / "README.md"


def _example() -> str:
    text = README.read_text(encoding="utf-8")
    part = text[text.index("## Python API"):]
    return re.search(r"```python\n(.*?)```", part, re.S).group(1)


@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> Path:
    from emoreact.pipeline.faces import PrepareSettings, render_video

    path = tmp_path_factory.mktemp("api") / "talk.mp4"
    render_video(path=path, settings=PrepareSettings(video_width=160, video_height=120,
                                                     video_schedule="0:3, 1:4.8, 2:3"),
                 rng=np.random.default_rng(0)).write()
    return path


def test_the_readme_example_runs(clip, tmp_path, monkeypatch):
    from emoreact.pipeline.react import iter_frames

    code = _example()
    assert len(code.strip().splitlines()) <= 12
    monkeypatch.chdir(tmp_path)  # no outputs/ here: load_models() takes the shipped models
    image = next(iter(iter_frames(clip))).image
    ns = {"image": image}
    exec(compile(code.replace('"talk.mp4"', repr(str(clip))), "README example", "exec"), ns)
    reaction, faces, levels, gesture = (ns[k] for k in ("reaction", "faces", "levels", "gesture"))
    assert {k: r.origin for k, r in ns["models"].files.items()} == {
        k: "shipped" for k in ("aam", "model", "trajectories", "fk")}
    assert (tmp_path / "outputs" / "react" / "talk" / "reaction.h5").is_file()
    assert reaction.n_frames > 40 and reaction.perception.face_found.mean() > 0.5
    assert len(faces) >= 1 and faces.landmarks.shape == (len(faces), 68, 2)
    assert levels.shape == (len(faces),) and np.all((levels >= 1) & (levels <= 5))
    assert gesture.kind == "happy" and gesture.report.ok and gesture.q.shape[0] == gesture.t.size


def test_api_pieces_agree_with_the_reaction(clip):
    """fit_faces + read_levels on one frame read the face as react does on that frame (same
    AAM, same network), and the settings and errors are the library's own."""
    models = emoreact.load_models(out=clip.parent / "none")
    settings = emoreact.ReactSettings(max_frames=5, annotate=False)
    r = emoreact.react_video(clip, models=models, settings=settings)
    assert r.n_frames == 5
    from emoreact.pipeline.react import iter_frames

    image = next(iter(iter_frames(clip))).image
    faces = emoreact.fit_faces(image, models)
    # react's first frame is a fresh Haar detection and fit too (on a crop around the box, so
    # not to the last bit): the same face, within a pixel or two on a 160x120 frame
    err = np.linalg.norm(faces.landmarks[0] - r.perception.landmarks[0], axis=1)
    assert np.median(err) < 2.0, np.median(err)
    assert emoreact.read_levels(faces.landmarks[0], models).shape == (1,)
    # all of one person's frames: the levels react read, with react's estimate of their neutral
    per = r.perception
    found = per.face_found
    np.testing.assert_allclose(emoreact.read_levels(per.landmarks[found], models),
                               per.raw_level[found], atol=1e-6)
    with pytest.raises(emoreact.ConfigError):
        emoreact.ReactSettings(smoothing="median")
    with pytest.raises(emoreact.ArtefactError, match="emoreact train"):
        emoreact.load_models(model=clip.parent / "nope.h5")
    empty = np.zeros((60, 80), np.uint8)
    assert len(emoreact.fit_faces(empty, models)) == 0


def test_importing_the_package_leaves_react_for_first_use():
    """``import emoreact`` (which the ``emoreact`` command does before it can catch Ctrl-C) does
    not import react's modules; the re-exported names still resolve, to react's own objects."""
    import subprocess
    import sys

    code = ("import sys, emoreact, emoreact.cli.main; "
            "print(int('emoreact.pipeline.react' in sys.modules), int('cv2' in sys.modules)); "
            "from emoreact.pipeline.react import react_video; "
            "print(int(emoreact.react_video is react_video), int('react_video' in dir(emoreact)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["0", "0", "1", "1"]
    with pytest.raises(AttributeError, match="no attribute 'react_vidoe'"):
        emoreact.react_vidoe  # noqa: B018
