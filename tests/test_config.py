"""The one config loader: defaults, user file, overrides, strictness, TOML text round trip."""

import tomllib

import pytest

from emoreact.pipeline.config import dumps_toml, load_config, resource_path, section
from emoreact.pipeline.errors import ConfigError


def test_defaults_have_a_section_per_stage():
    cfg = load_config()
    for name in ("run", "prepare", "fit_aam", "train", "xinren", "trajectory", "react"):
        assert name in cfg
    assert resource_path("default.toml").is_file()


def test_user_file_then_overrides_win(tmp_path):
    user = tmp_path / "u.toml"
    user.write_text("[run]\nseed = 5\nout = 'elsewhere'\n")
    cfg = load_config(user, {"run": {"seed": 9, "out": None}})
    assert cfg["run"]["seed"] == 9          # the command line beats the file
    assert cfg["run"]["out"] == "elsewhere"  # None means "option not given"


def test_unknown_key_and_bad_toml_are_config_errors(tmp_path):
    typo = tmp_path / "typo.toml"
    typo.write_text("[run]\nsed = 5\n")
    with pytest.raises(ConfigError, match=r"typo.toml: unknown config key 'run.sed'"):
        load_config(typo)
    broken = tmp_path / "broken.toml"
    broken.write_text("[run\n")
    with pytest.raises(ConfigError, match="malformed TOML"):
        load_config(broken)
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "none.toml")
    with pytest.raises(ConfigError, match="no section"):
        section(load_config(), "nope")


def test_dumps_toml_round_trips():
    data = {"b": {"x": 1, "y": [1.5, 2.0], "s": 'a "q"\n', "flag": False, "deep": {"z": -3}},
            "a": 2}
    assert tomllib.loads(dumps_toml(data)) == data
    assert dumps_toml(data) == dumps_toml(dict(reversed(list(data.items()))))  # stable order
