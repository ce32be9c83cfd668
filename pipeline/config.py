"""The one configuration loader.

The packaged ``configs/default.toml`` (installed as ``emoreact.configs``) holds one section per
stage and every key a stage reads. A user's ``--config FILE`` is merged over it (a key the default
does not know is an error, so typos never pass silently), then command-line options over that. The
resolved section(s) a stage used are stored, as TOML text, in every artefact it writes.
"""

from __future__ import annotations

import copy
import math
import os
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from .errors import ConfigError

__all__ = ["default_config_text", "dumps_toml", "load_config", "resource_path", "section"]


def resource_path(*parts: str) -> Path:
    """Path of a file shipped in the ``configs/`` folder (e.g. ``"robots", "hoap3_upper.urdf"``)."""
    return Path(str(resources.files("emoreact.configs").joinpath(*parts)))


def default_config_text() -> str:
    return resource_path("default.toml").read_text(encoding="utf-8")


def _kind(value: Any) -> str | None:
    """What a TOML value is, for the type check of user values (None: a list, not checked)."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, Mapping):
        return "a table"
    return None


def _merge(base: dict[str, Any], over: Mapping[str, Any], where: str, strict: bool) -> None:
    for key, value in over.items():
        if value is None:
            continue  # an option the user did not give
        here = f"{where}.{key}" if where else key
        if strict and key not in base:
            known = ", ".join(sorted(base)) or "none"
            raise ConfigError(f"unknown config key {here!r} (known here: {known})")
        # a string where the default is a number (or a bool, or a table) would only fail later,
        # inside a stage, as an internal error; lists are left to the stage (some keys take a
        # number or a list)
        want, got = _kind(base.get(key)), _kind(value)
        if strict and want is not None and got is not None and want != got:
            raise ConfigError(f"config key {here!r} must be {want}, got {value!r}")
        if isinstance(value, Mapping) and isinstance(base.get(key), dict):
            _merge(base[key], value, here, strict)
        else:
            base[key] = copy.deepcopy(value)


def load_config(
    path: str | os.PathLike | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Resolve the configuration: packaged defaults, then ``path``, then ``overrides``.

    Parameters
    ----------
    path : path-like, optional
        A user TOML file whose keys must exist in the defaults.
    overrides : mapping, optional
        Nested ``{section: {key: value}}``; ``None`` values are ignored (options not given).

    Raises
    ------
    ConfigError
        Unreadable or malformed TOML, or a key the defaults do not have.
    """
    config = tomllib.loads(default_config_text())
    if path is not None:
        p = Path(path)
        try:
            user = tomllib.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"{p}: config file does not exist") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{p}: cannot read config file ({exc})") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: malformed TOML ({exc})") from None
        try:
            _merge(config, user, "", strict=True)
        except ConfigError as exc:
            raise ConfigError(f"{p}: {exc}") from None
    if overrides:
        _merge(config, overrides, "", strict=True)
    return config


def section(config: Mapping[str, Any], *names: str) -> dict[str, Any]:
    """The nested section ``config[names[0]][names[1]]...`` (a copy), or ConfigError."""
    node: Any = config
    for i, name in enumerate(names):
        if not isinstance(node, Mapping) or name not in node:
            raise ConfigError(f"config has no section [{'.'.join(names[: i + 1])}]")
        node = node[name]
    return copy.deepcopy(dict(node))


# --------------------------------------------------------------------------------- TOML writing


def _toml_key(key: str) -> str:
    if key and all(c.isalnum() or c in "-_" for c in key):
        return key
    return '"' + key.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        esc = value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
        return f'"{esc}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if hasattr(value, "item"):  # numpy scalar
        return _toml_value(value.item())
    if isinstance(value, os.PathLike):
        return _toml_value(os.fspath(value))
    raise ConfigError(f"cannot write {type(value).__name__} to TOML")


def dumps_toml(config: Mapping[str, Any]) -> str:
    """Serialise a nested dict of scalars and lists to TOML text (keys in a stable order)."""
    out: list[str] = []
    _emit(config, "", out)
    return "\n".join(out).strip("\n") + ("\n" if out else "")


def _emit(config: Mapping[str, Any], prefix: str, out: list[str]) -> None:
    scalars = [k for k in sorted(config) if not isinstance(config[k], Mapping) and config[k] is not None]
    tables = [k for k in sorted(config) if isinstance(config[k], Mapping)]
    if prefix and (scalars or not tables):
        out.append(f"[{prefix}]")
    out.extend(f"{_toml_key(k)} = {_toml_value(config[k])}" for k in scalars)
    for k in tables:
        out.append("")
        _emit(config[k], f"{prefix}.{_toml_key(k)}" if prefix else _toml_key(k), out)
