"""Global CLI behaviour: help, version, one-line errors with exit codes 2 (usage) and 1 (failure)."""

import subprocess
import sys
from pathlib import Path

from click.testing import CliRunner

from emoreact.cli.main import cli

EMOREACT = Path(sys.executable).with_name("emoreact")


def test_help_and_version():
    runner = CliRunner()
    res = runner.invoke(cli, ["--help"])
    assert res.exit_code == 0 and "--seed" in res.output and "--out" in res.output
    res = runner.invoke(cli, ["--version"])
    assert res.exit_code == 0 and "emoreact, version" in res.output


def test_unknown_command_is_a_one_line_usage_error():
    res = subprocess.run([str(EMOREACT), "no-such-stage"], capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0
    assert res.stderr.startswith("emoreact: error: No such command 'no-such-stage'")


def test_bad_option_value_is_exit_2():
    res = subprocess.run([str(EMOREACT), "--seed", "abc", "prepare"], capture_output=True, text=True)
    assert res.returncode == 2 and "Invalid value for '--seed'" in res.stderr
    assert "Traceback" not in res.stderr
