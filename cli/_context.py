"""What every stage command needs: resolved config, seed, output folder, progress and messages."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import click
import numpy as np

from ..pipeline.config import load_config, section
from ..pipeline.settings import RunSettings, Settings
from ..pipeline.streams import stream

T = TypeVar("T")
S = TypeVar("S", bound=Settings)


@dataclass
class RunContext:
    """Global options resolved once; passed to stage commands with ``@click.pass_obj``."""

    quiet: bool = False
    debug: bool = False
    seed: int = 0
    config_file: str | None = None
    out: Path = Path("outputs")
    overrides: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def create(cls, *, quiet: bool, debug: bool, seed: int | None, config_file: str | None,
               out_dir: str | None) -> "RunContext":
        base = load_config(config_file)  # validates the user's file early: one clear line
        run = RunSettings.from_config(base["run"], seed=seed, out=out_dir or None)
        return cls(quiet=quiet, debug=debug, seed=run.seed, config_file=config_file,
                   out=Path(run.out))

    # -- configuration -----------------------------------------------------------------------
    def config(self, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The full resolved config: defaults, ``--config`` file, then ``overrides``
        (``{section: {key: value}}``, None values meaning "option not given")."""
        cfg = load_config(self.config_file, overrides)
        cfg["run"]["seed"] = self.seed
        cfg["run"]["out"] = str(self.out)
        return cfg

    def settings(self, cls: type[S], **options: Any) -> S:
        """``cls``'s section resolved from the defaults, ``--config`` and ``options`` (None values
        meaning "option not given"), validated by the settings class."""
        names = cls.SECTION.split(".")
        over: dict[str, Any] = dict(options)
        for name in reversed(names):
            over = {name: over}
        return cls.from_config(section(self.config(over), *names))

    def rng(self, name: str) -> np.random.Generator:
        """The run's random stream ``name`` (see :data:`emoreact.pipeline.streams.STREAMS`)."""
        return stream(self.seed, name)

    # -- paths ---------------------------------------------------------------------------------
    def path(self, *parts: str | Path) -> Path:
        """A path under the output folder (absolute parts are kept as given)."""
        return self.out.joinpath(*parts)

    # -- terminal ------------------------------------------------------------------------------
    @property
    def show_progress(self) -> bool:
        return not self.quiet and sys.stderr.isatty()

    def progress(self, iterable: Iterable[T], *, total: int | None = None, desc: str = "",
                 unit: str = "it") -> Iterable[T]:
        """A tqdm bar on a terminal; the bare iterable with ``--quiet`` or when not a TTY."""
        if not self.show_progress:
            return iterable
        from tqdm import tqdm

        return tqdm(iterable, total=total, desc=desc, unit=unit, leave=False, dynamic_ncols=True)

    def echo(self, message: str) -> None:
        """A result line for the user (stdout), silent with ``--quiet``."""
        if not self.quiet:
            click.echo(message)

    def warn(self, message: str) -> None:
        """A warning line on stderr (always shown)."""
        click.echo(f"emoreact: warning: {message}", err=True)
