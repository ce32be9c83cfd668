"""The ``emoreact`` command: global options, error handling, and the stage subcommands.

Stage commands live in their own modules (``cli/prepare.py``, ...) and are imported only when run,
so ``emoreact --help`` stays fast and a broken optional stage cannot break the others.
"""

from __future__ import annotations

import errno
import importlib
import os
import signal
import sys
import threading
import traceback
import warnings

import click

from ..pipeline import __version__
from ..pipeline.errors import EmoreactError, EmoreactWarning, ResourceError

# name -> "module:function" under emoreact.cli. Add one line per stage command.
COMMANDS: dict[str, tuple[str, str]] = {
    "prepare": ("prepare:prepare", "Make dataset.h5: synthetic faces (default) or import real ones."),
    "fit-aam": ("fit_aam:fit_aam", "Build an Active Appearance Model and fit it to every face."),
    "train": ("train:train", "Train the emotion-level network (DE, backprop or hybrid)."),
    "xinren": ("xinren:xinren", "XIN-REN face robot: collect, fit-fk, imitate."),
    "trajectory": ("trajectory:trajectory", "HOAP-3 gesture trajectories verified by inverse dynamics."),
    "react": ("react:react", "React to a video: read the face's emotion and plan both robots."),
    "report": ("report:report", "Write <out>/reproduce/REPORT.md from the run's artefacts."),
    "models": ("models:models", "The models react uses (run's or shipped); rebuild the shipped ones."),
    "policy": ("policy:policy", "Approach/avoid policy of the mobile base: Q-learning vs value iteration."),
    "classify": ("classify:classify", "CNN expression classifier (seed 002's 7 classes, seed 003's valence)."),
    "gestures": ("gestures:gestures", "Body-gesture intent from a video's pose (BlazePose) or OpenPose keypoints by an LSTM (seed 002 §4)."),
}


class StageFailed(click.ClickException):
    """A user-fixable failure (an :class:`EmoreactError`) or a bug, shown as one line."""

    exit_code = 1

    def show(self, file=None) -> None:  # noqa: ANN001 - click's signature
        click.echo(f"emoreact: error: {self.format_message()}", err=True)


class LazyGroup(click.Group):
    """A group whose subcommands are imported on first use, and which turns every failure into
    one line on stderr (exit 1) — also under click's test runner — unless ``--debug``."""

    def main(self, args=None, prog_name=None, complete_var=None,  # noqa: ANN001, ANN201
             standalone_mode=True, **extra):
        _one_line_warnings()
        try:
            rv = super().main(args=args, prog_name=prog_name, complete_var=complete_var,
                              standalone_mode=False, **extra)
        except click.UsageError as exc:
            hint = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
            click.echo(f"emoreact: error: {exc.format_message()}{hint}", err=True)
            code = 2
        except click.ClickException as exc:
            exc.show()
            code = exc.exit_code
        except click.Abort:
            click.echo("emoreact: interrupted", err=True)
            code = 130
        else:
            code = rv if isinstance(rv, int) else 0
        if not standalone_mode:
            return code
        sys.exit(code)

    def invoke(self, ctx: click.Context):  # noqa: ANN201
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.ClickException, click.Abort):
            raise
        except EmoreactError as exc:
            if _debug(ctx):
                traceback.print_exc()
            raise StageFailed(str(exc)) from exc
        except KeyboardInterrupt:
            raise click.Abort() from None
        except MemoryError:
            if _debug(ctx):
                traceback.print_exc()
            raise StageFailed(str(ResourceError(
                "out of memory (the settings ask for more than this machine has; use smaller "
                "sizes)"))) from None
        except OSError as exc:
            if _debug(ctx):
                traceback.print_exc()
            if exc.errno not in _OS_USER_ERRORS:
                raise StageFailed(f"internal error: {type(exc).__name__}: {exc} "
                                  "(run with --debug for the traceback)") from exc
            raise StageFailed(_os_message(exc)) from exc
        except Exception as exc:  # a bug: still one line unless --debug
            if _debug(ctx):
                traceback.print_exc()
            raise StageFailed(f"internal error: {type(exc).__name__}: {exc} "
                              "(run with --debug for the traceback)") from exc

    def list_commands(self, ctx: click.Context) -> list[str]:
        return [name for name in COMMANDS if self._load(name, quiet=True) is not None]

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        return self._load(name, quiet=False)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(n, h) for n, (_, h) in COMMANDS.items() if self._load(n, quiet=True) is not None]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)

    @staticmethod
    def _load(name: str, quiet: bool) -> click.Command | None:
        if name not in COMMANDS:
            return None
        target, _ = COMMANDS[name]
        module_name, attr = target.split(":")
        try:
            module = importlib.import_module(f"{__package__}.{module_name}")
        except ModuleNotFoundError as exc:
            if quiet and exc.name == f"{__package__}.{module_name}":
                return None  # stage not built yet
            raise
        return getattr(module, attr)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="emoreact")
@click.option("--quiet", "-q", is_flag=True, help="No progress bars or chatter.")
@click.option("--debug", is_flag=True, help="Show the full traceback on errors.")
@click.option("--seed", type=int, default=None, help="Random seed (default: [run] seed, 0).")
@click.option("--config", "config_file", type=click.Path(dir_okay=False), default=None,
              help="A TOML file overriding configs/default.toml.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Folder artefacts are read from and written to (default: outputs).")
@click.pass_context
def cli(ctx: click.Context, quiet: bool, debug: bool, seed: int | None,
        config_file: str | None, out_dir: str | None) -> None:
    """emoreact: emotion-driven robot reactions, as an offline batch pipeline.

    \b
    emoreact prepare && emoreact fit-aam && emoreact train && emoreact react video.mp4
    """
    from ._context import RunContext  # numpy and the config: after main() can catch Ctrl-C

    ctx.obj = RunContext.create(quiet=quiet, debug=debug, seed=seed,
                                config_file=config_file, out_dir=out_dir)


#: OSErrors that are the machine's or the user's (a full disk, a file-size limit, a read-only or
#: forbidden folder), reported as one line naming the file, never as an internal error
_OS_USER_ERRORS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EACCES, errno.EPERM,
                   errno.EROFS, errno.ENOENT, errno.ENOTDIR, errno.EISDIR, errno.ENAMETOOLONG,
                   errno.ELOOP}


def _os_message(exc: OSError) -> str:
    from ..pipeline.artefacts import os_error_cause

    where = f"{exc.filename}: " if exc.filename is not None else ""
    return f"{where}{os_error_cause(exc)}"


def _one_line_warnings() -> None:
    """Show every :class:`EmoreactWarning` (a truncated video, ...) as one stderr line."""
    shown = warnings.showwarning
    if getattr(shown, "_emoreact", False):
        return

    def show(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001
        if issubclass(category, EmoreactWarning):
            click.echo(f"emoreact: warning: {message}", err=True)
        else:
            shown(message, category, filename, lineno, file, line)

    show._emoreact = True  # type: ignore[attr-defined]
    warnings.showwarning = show


def _debug(ctx: click.Context) -> bool:
    from ._context import RunContext

    obj = ctx.find_object(RunContext)
    # the root's parsed --debug covers failures before RunContext exists (a bad --config file)
    # when the CLI runs in-process (main(argv), click's test runner), where sys.argv lacks it
    return bool(obj and obj.debug) or bool(ctx.find_root().params.get("debug")) \
        or "--debug" in sys.argv


def _unsafe_for_interrupt(frame) -> bool:  # noqa: ANN001 - a frame object
    """Whether a KeyboardInterrupt raised in ``frame`` could be swallowed: inside a destructor or
    weakref callback (Python prints "Exception ignored" and goes on) or inside h5py."""
    while frame is not None:
        code = frame.f_code
        name = code.co_filename
        if code.co_name == "__del__" or name.endswith(("weakref.py", "_weakrefset.py")) \
                or f"{os.sep}h5py{os.sep}" in name:
            return True
        frame = frame.f_back
    return False


def _on_interrupt(signum: int, frame) -> None:  # noqa: ANN001 - a frame object
    """SIGINT: a KeyboardInterrupt where it cannot be swallowed; if it arrives inside a destructor
    or h5py, the signal is sent again 20 ms later instead (so Ctrl-C always ends the run, exit
    130, and never lets it finish after a traceback)."""
    if frame is not None and _unsafe_for_interrupt(frame):
        timer = threading.Timer(0.02, os.kill, (os.getpid(), signal.SIGINT))
        timer.daemon = True
        timer.start()
        return
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point. Exit codes: 0 ok, 1 failure, 2 usage error, 130 on Ctrl-C.

    Ctrl-C is one line and exit 130 at any moment after start-up (artefact writes hold it until
    the file is closed and then remove the partial file: :mod:`emoreact.pipeline.artefacts`),
    and ignored once the exit code is known: ``main`` ends the process. A
    file-size limit (``ulimit -f``) makes writes fail with EFBIG, reported as one line, instead of
    killing the process with SIGXFSZ.
    """
    if hasattr(signal, "SIGXFSZ"):
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    owned = signal.getsignal(signal.SIGINT) is signal.default_int_handler
    if owned:
        signal.signal(signal.SIGINT, _on_interrupt)
    try:
        code = cli.main(args=argv, prog_name="emoreact", standalone_mode=False)
    except KeyboardInterrupt:  # between click's own handling and the exit
        click.echo("emoreact: interrupted", err=True)
        code = 130
    if owned:
        # the run is over and its files are closed. Python's finalisation puts a handler it
        # installed back to the default before the process is gone, so a Ctrl-C in that last
        # moment would end it by the signal, silently (exit -2) instead of with this code
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    main()
