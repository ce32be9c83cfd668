"""emoreact's library: one module (or small package) per stage, pure functions over numpy arrays.

No click and no printing here; the CLI in :mod:`emoreact.cli` parses options, loads config,
calls these functions and writes artefacts through :mod:`emoreact.pipeline.artefacts`.
"""

from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("emoreact")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

from .errors import (  # noqa: E402
    ArtefactError,
    ConfigError,
    EmoreactError,
    InputError,
    LimitViolation,
    NoFaceError,
)

__all__ = [
    "__version__",
    "ArtefactError",
    "ConfigError",
    "EmoreactError",
    "InputError",
    "LimitViolation",
    "NoFaceError",
]
