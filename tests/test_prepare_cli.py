"""`emoreact prepare`: synthetic data set, resume, video, pts import, one-line errors."""

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
from click.testing import CliRunner

from emoreact.cli.main import cli
from emoreact.pipeline.artefacts import read_artefact, read_header
from emoreact.pipeline.dataset import read_dataset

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
    truth = read_artefact(out.with_suffix(".h5"), "emoreact.video_truth")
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
