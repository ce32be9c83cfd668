"""`emoreact prepare`: synthetic data set, resume, video, pts import, one-line errors; the
library calls behind it and their settings."""

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from emoreact.cli.main import cli
from emoreact.pipeline.artefacts import artefact_differences, read_artefact, read_header
from emoreact.pipeline.config import load_config
from emoreact.pipeline.dataset import read_dataset
from emoreact.pipeline.errors import ConfigError
from emoreact.pipeline.faces import PrepareSettings, render_dataset, render_video
from emoreact.pipeline.registry import ARTEFACTS
from emoreact.pipeline.streams import stream

EMOREACT = Path(sys.executable).with_name("emoreact")


def _run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_prepare_synthetic_writes_dataset_and_sheet_then_skips(tmp_path):
    res = _run("--out", tmp_path, "--seed", 4, "prepare", "--subjects", 3, "--per-subject", 4,
               "--size", 64)
    assert res.exit_code == 0, res.output
    ds = read_dataset(tmp_path / "dataset.h5")
    assert ds.n == 12 and ds.images.shape == (12, 64, 64) and ds.source == "synthetic"
    assert len(np.unique(ds.subject)) == 3
    assert cv2.imread(str(tmp_path / "dataset_contact_sheet.png")) is not None
    head = read_header(tmp_path / "dataset.h5")
    assert head["seed"] == 4 and "subjects = 3" in head["config"]
    again = _run("--out", tmp_path, "--seed", 4, "prepare", "--subjects", 3, "--per-subject", 4,
                 "--size", 64)
    assert again.exit_code == 0 and "is current" in again.output
    # a different seed rebuilds, and gives different images
    res = _run("--out", tmp_path, "--seed", 5, "prepare", "--subjects", 3, "--per-subject", 4,
               "--size", 64, "--color")
    assert res.exit_code == 0 and "wrote" in res.output
    assert read_dataset(tmp_path / "dataset.h5").images.shape == (12, 64, 64, 3)


def test_prepare_bad_options_are_one_line(tmp_path):
    res = _run("--out", tmp_path, "prepare", "--subjects", 0)
    assert res.exit_code == 1 and "subjects" in res.output and res.output.count("\n") == 1
    res = _run("--out", tmp_path, "prepare", "--source", "pts", tmp_path / "missing")
    assert res.exit_code == 1 and "missing" in res.output and res.output.count("\n") == 1
    res = _run("--out", tmp_path, "prepare", "--source", "xyz", tmp_path)
    assert res.exit_code == 2
    res = _run("--out", tmp_path, "prepare", "video", tmp_path / "v.mp4", "--schedule", "0:3,1:7")
    assert res.exit_code == 1 and "levels must lie in [1, 5]" in res.output
    assert not (tmp_path / "dataset.h5").exists() and not (tmp_path / "v.mp4").exists()


def test_prepare_source_pts_round_trips_synthetic_landmarks(tmp_path, synthetic_dataset):
    """Write three synthetic faces as image + iBUG .pts files, import them through the CLI."""
    folder = tmp_path / "faces"
    folder.mkdir()
    for i in range(3):
        cv2.imwrite(str(folder / f"f{i}.png"), synthetic_dataset.images[i])
        rows = "\n".join(f"{x + 1:.3f} {y + 1:.3f}" for x, y in synthetic_dataset.landmarks[i])
        (folder / f"f{i}.pts").write_text(f"version: 1\nn_points: 68\n{{\n{rows}\n}}\n")
    res = _run("--out", tmp_path / "o", "prepare", "--source", "pts", folder, "--size", 96)
    assert res.exit_code == 0, res.output
    ds = read_dataset(tmp_path / "o" / "dataset.h5")
    assert ds.n == 3 and ds.source == "pts" and ds.n_points == 68 and ds.images.shape[1:] == (96, 96)


def test_prepare_source_cmu_and_a_wrong_size_pgm(tmp_path, synthetic_dataset):
    folder = tmp_path / "cmu"
    folder.mkdir()
    for i, (user, expr) in enumerate([("an2i", "happy"), ("an2i", "sad"), ("bpm", "angry"),
                                      ("bpm", "neutral")]):
        img = cv2.resize(synthetic_dataset.images[i], (128, 120))
        cv2.imwrite(str(folder / f"{user}_straight_{expr}_open.pgm"), img)
    res = _run("--out", tmp_path / "o", "prepare", "--source", "cmu", folder)
    assert res.exit_code == 0, res.output
    ds = read_dataset(tmp_path / "o" / "dataset.h5")
    assert ds.n == 4 and ds.source == "cmu" and not ds.has_landmarks.any()
    assert (tmp_path / "o" / "dataset_contact_sheet.png").exists()
    cv2.imwrite(str(folder / "bpm_left_sad_open.pgm"), np.zeros((60, 64), np.uint8))
    res = _run("--out", tmp_path / "p", "prepare", "--source", "cmu", folder, "--cmu-scale", "1")
    assert res.exit_code == 1 and "bpm_left_sad_open.pgm" in res.output
    assert not (tmp_path / "p" / "dataset.h5").exists()


def test_prepare_video_decodes_with_truth(tmp_path):
    out = tmp_path / "v.mp4"
    res = _run("--out", tmp_path, "prepare", "video", out, "--schedule", "0:3, 0.6:1, 1.2:5",
               "--fps", 5, "--width", 96, "--height", 80)
    assert res.exit_code == 0, res.output
    cap = cv2.VideoCapture(str(out))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    truth = read_artefact(out.with_suffix(".h5"), ARTEFACTS["video_truth"])
    assert n == 7 == len(truth["level"])
    np.testing.assert_allclose(truth["level"][[0, 3, 6]], [3, 1, 5], atol=1e-5)


def test_prepare_as_a_subprocess(tmp_path):
    res = subprocess.run([str(EMOREACT), "--quiet", "--out", str(tmp_path), "prepare",
                          "--subjects", "2", "--per-subject", "3", "--size", "64"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert read_dataset(tmp_path / "dataset.h5").n == 6
    res = subprocess.run([str(EMOREACT), "--out", str(tmp_path), "prepare", "--size", "8"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 1 and res.stderr.startswith("emoreact: error:")
    assert "Traceback" not in res.stderr


# ---------------------------------------------------------------------------------- library


def test_the_library_calls_make_what_the_cli_makes(tmp_path):
    """Same settings and named streams: the same arrays, stored config and seed."""
    cli_out, lib_out = tmp_path / "cli", tmp_path / "lib"
    res = _run("--out", cli_out, "--seed", 4, "prepare", "--subjects", 2, "--per-subject", 3,
               "--size", 64)
    assert res.exit_code == 0, res.output
    settings = PrepareSettings(subjects=2, images_per_subject=3, image_size=64)
    ds = render_dataset(settings=settings, rng=stream(4, "prepare.faces"))
    written = ds.write(lib_out / "dataset.h5", seed=4, sheet=settings.contact_sheet)
    assert [p.name for p in written] == ["dataset.h5", "dataset_contact_sheet.png"]
    assert artefact_differences(cli_out / "dataset.h5", written[0]) == []
    np.testing.assert_array_equal(read_dataset(cli_out / "dataset.h5").images, ds.images)
    assert (cli_out / "dataset_contact_sheet.png").read_bytes() == written[1].read_bytes()
    assert ds.summary() in res.output
    # the video: same mp4 bytes, same truth
    video = ["--schedule", "0:3, 0.4:5", "--fps", 5, "--width", 96, "--height", 80]
    res = _run("--out", cli_out, "--seed", 4, "prepare", "video", cli_out / "v.mp4", *video)
    assert res.exit_code == 0, res.output
    settings = PrepareSettings(video_schedule="0:3, 0.4:5", video_fps=5.0, video_width=96,
                               video_height=80)
    clip = render_video(path=lib_out / "v.mp4", settings=settings, rng=stream(4, "prepare.video"))
    clip.write(seed=4)
    assert (cli_out / "v.mp4").read_bytes() == (lib_out / "v.mp4").read_bytes()
    assert artefact_differences(cli_out / "v.h5", lib_out / "v.h5") == []


def test_prepare_settings_defaults_are_the_config_file():
    assert PrepareSettings().as_config() == load_config()["prepare"]
    assert PrepareSettings.from_config(load_config()["prepare"]) == PrepareSettings()
    # kept as given: an int fps stays an int (the stored config text must not change)
    assert PrepareSettings(video_fps=25).as_config()["video_fps"] == 25
    keys = PrepareSettings().dataset_section()
    assert "subjects" in keys and not any(k.startswith(("video_", "augment")) for k in keys)
    assert "augment_levels" in PrepareSettings(augment=2).dataset_section()
    video = PrepareSettings().video_section()
    assert "video_fps" in video and "clutter" in video and "augment" not in video


@pytest.mark.parametrize("bad, words", [
    ({"subjects": 0}, "--subjects"),
    ({"images_per_subject": 2.5}, "integer"),
    ({"image_size": 8}, "image_size"),
    ({"split": [0.7, 0.2, 0.2]}, "summing to 1"),
    ({"split": [0.5, 0.5]}, "split"),
    ({"split": [1.2, -0.2, 0.0]}, "split"),
    ({"color": 1}, "true or false"),
    ({"other_fraction": 1.5}, "other_fraction"),
    ({"max_pose_deg": 60.0}, "max_pose_deg"),
    ({"speech_max": 0.5}, "speech_max"),
    ({"contact_sheet": -1}, "contact_sheet"),
    ({"video_width": 99}, "even"),
    ({"video_height": 32}, "video_height"),
    ({"video_fps": 0.0}, "fps"),
    ({"video_schedule": "1:3, 2:4"}, "start at 0"),
])
def test_bad_prepare_settings_are_refused_by_the_settings(bad, words):
    with pytest.raises(ConfigError, match=words):
        PrepareSettings(**bad)
    with pytest.raises(ConfigError, match=words):
        PrepareSettings().replace(**bad)


def test_an_unknown_prepare_key_is_an_error():
    with pytest.raises(ConfigError, match="unknown config key.*'nope'"):
        PrepareSettings.from_config({"nope": 1})
