"""REPORT.md: built from whatever artefacts a run has, pointing at the command for what is missing."""

import numpy as np
from click.testing import CliRunner

from emoreact.cli.main import cli
from emoreact.pipeline.artefacts import write_artefact
from emoreact.pipeline.report import build_report


def test_empty_run_names_the_command_for_each_missing_stage(tmp_path):
    text = build_report(tmp_path)
    assert text.startswith("# emoreact — reproduction report")
    for command in ("emoreact prepare", "emoreact fit-aam", "emoreact train",
                    "emoreact trajectory build", "emoreact react VIDEO"):
        assert f"`{command}" in text


def test_sections_read_the_artefacts_and_include_stage_tables(tmp_path):
    n = 10
    split = np.array([0] * 6 + [2] * 4, np.int8)
    write_artefact(tmp_path / "features.h5", "emoreact.features", {
        "split": split, "detected": np.array([True] * 9 + [False]),
        "converged": np.array([True] * 8 + [False] * 2), "time_ms": np.full(n, 2.0, np.float32),
        "nme": np.array([0.01] * 7 + [0.2, 0.02, np.nan], np.float32)})
    sweep = tmp_path / "train_sweep"
    sweep.mkdir()
    (sweep / "table1.md").write_text("# Table 1\n\n| a | b |\n|---|---|\n| 1 | 2 |\n")
    text = build_report(tmp_path)
    # 3 of 4 test faces detected; of those the NME below 0.08 is 2 of 3
    assert "Haar detection: 75.0 % of test faces" in text
    assert "66.7 % below 0.08" in text
    assert "### Table 1" in text and "| 1 | 2 |" in text


def test_report_command_writes_report_atomically(tmp_path):
    res = CliRunner().invoke(cli, ["--out", str(tmp_path), "report"])
    assert res.exit_code == 0, res.output
    report = tmp_path / "reproduce" / "REPORT.md"
    assert report.is_file() and not (tmp_path / "reproduce" / "REPORT.md.partial").exists()
