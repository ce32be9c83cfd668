"""emoreact's library: one module (or small package) per stage.

Each stage is a keyword-only function from inputs and typed settings (:mod:`.settings`, one
frozen dataclass per config section) to a result object that writes its own artefact (through
:mod:`.artefacts`, with the kind from :mod:`.registry`); random draws come from the named
streams of :mod:`.streams`. No click and no printing here: the CLI in :mod:`emoreact.cli` turns
options into settings, calls the stage and prints its summary line; ``import emoreact`` is the
public API over the same functions.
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
