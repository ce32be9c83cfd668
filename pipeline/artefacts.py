"""The one module that reads and writes emoreact's HDF5 artefacts.

Every artefact is an HDF5 file with these root attributes (the kinds, their files, schemas and
making commands are listed in :mod:`.registry` and the README's "Architecture" section):

``schema``          e.g. ``"emoreact.dataset"``
``schema_version``  int; readers refuse other versions
``emoreact_version``, ``created`` (ISO 8601 UTC), ``seed``
``config``          the resolved TOML text that shaped it
``inputs``          JSON list of ``{"path": ..., "sha256": ...}`` of the artefacts it was made from

Arrays are addressed by ``/``-separated names (``"scale0/shape_modes"``); a dataset's unit goes in
its ``units`` attribute. Writes are atomic: the whole file is first built in memory (HDF5's core
driver, so HDF5 itself never meets a full disk), then ``name.h5.partial`` is written, fsynced and
``os.replace``-d over ``name.h5``, so an interrupted run never leaves a file that looks complete.
uint8 image stacks are stored gzip-compressed and chunked one image per chunk.

What a write guarantees (README "Reliability"):

* it never replaces a file it was made from, nor an existing file of another kind (a different
  ``schema``, or not an emoreact artefact at all): :func:`check_destination`, which stages also call
  up front, before any work;
* Ctrl-C (SIGINT) during a write is held until the file is closed, then the ``.partial`` is removed
  and :class:`KeyboardInterrupt` raised: the previous artefact stays as it was;
* a full disk or a file-size limit (ENOSPC, EDQUOT, EFBIG) is one :class:`~.errors.ResourceError`
  naming the file and the cause; the ``.partial`` is removed and the previous artefact stays.

Reads check what they read: :func:`check_values` (finite, and positive where a loader says so) for
the loaders, and a dataset whose declared size exceeds the available memory is refused before it
is read (:func:`~.settings.check_memory`).

Stages never open HDF5 by hand: they call :func:`write_artefact`, :func:`read_artefact`,
:func:`open_artefact` (row-wise reads of large stacks) and :func:`is_current` (resume support).
"""

from __future__ import annotations

import datetime as _dt
import errno
import fnmatch
import hashlib
import json
import os
import signal
import threading
from contextlib import contextmanager
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .config import dumps_toml
from .errors import ArtefactError, ResourceError
from .registry import ARTEFACTS, ArtefactKind

__all__ = [
    "ARTEFACTS",
    "VOLATILE_ARRAYS",
    "VOLATILE_ATTRS",
    "Artefact",
    "ArtefactKind",
    "ArtefactReader",
    "artefact_differences",
    "check_destination",
    "check_values",
    "describe_os_error",
    "os_error_cause",
    "file_sha256",
    "input_record",
    "is_current",
    "open_artefact",
    "read_artefact",
    "read_header",
    "write_artefact",
    "write_bytes",
]

_ROOT_KEYS = ("schema", "schema_version", "emoreact_version", "created", "config", "seed", "inputs")
_JSON_PREFIX = "json:"
_STR = h5py.string_dtype("utf-8")


Schema = str | ArtefactKind  # a registry entry (preferred) or a bare schema name


def _schema(schema: Schema | None, version: int | None) -> tuple[str | None, int | None]:
    """``(schema name, version)`` from a registry entry (its version wins) or a bare name."""
    if isinstance(schema, ArtefactKind):
        return schema.schema, schema.version
    return schema, version


def file_sha256(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """SHA-256 hex digest of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def input_record(path: str | os.PathLike) -> dict[str, str]:
    """The ``inputs`` entry for a file this artefact was made from: path and SHA-256."""
    p = Path(path)
    if not p.is_file():
        raise ArtefactError(f"{p}: input file does not exist")
    return {"path": str(p), "sha256": file_sha256(p)}


@dataclass
class Artefact:
    """An artefact read into memory.

    Attributes
    ----------
    path : Path
    schema : str
    schema_version : int
    attrs : dict
        Root attributes other than the standard ones (stage-specific metadata).
    config : str
        The resolved TOML text stored with the artefact.
    seed : int or None
    inputs : list of dict
        ``{"path", "sha256"}`` of the artefacts it was made from.
    arrays : dict of str to ndarray
        Every dataset by its ``/``-separated name (strings come back as ``str`` arrays).
    array_attrs : dict of str to dict
        Per-dataset attributes, e.g. ``{"landmarks": {"units": "px"}}``.
    """

    path: Path
    schema: str
    schema_version: int
    attrs: dict[str, Any] = field(default_factory=dict)
    config: str = ""
    seed: int | None = None
    inputs: list[dict[str, str]] = field(default_factory=list)
    emoreact_version: str = ""
    created: str = ""
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    array_attrs: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.arrays[name]
        except KeyError:
            raise ArtefactError(
                f"{self.path}: has no dataset {name!r} (schema {self.schema} v{self.schema_version})"
            ) from None

    def __contains__(self, name: str) -> bool:
        return name in self.arrays

    def units(self, name: str) -> str | None:
        """The ``units`` attribute of dataset ``name``, or None."""
        return self.array_attrs.get(name, {}).get("units")


# ----------------------------------------------------------------------------------------- write


def _encode_attr(value: Any) -> Any:
    if isinstance(value, (dict, list, tuple)) and not _is_homogeneous_numeric(value):
        return _JSON_PREFIX + json.dumps(value, sort_keys=True, default=_json_default)
    if isinstance(value, (np.generic,)):
        return value.item()
    if value is None:
        return _JSON_PREFIX + "null"
    return value


def _is_homogeneous_numeric(value: Any) -> bool:
    if isinstance(value, dict):
        return False
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError):
        return False
    return arr.dtype.kind in "biuf" and arr.ndim >= 1


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot store {type(obj).__name__} as an attribute")


def _decode_attr(value: Any) -> Any:
    if isinstance(value, bytes):
        value = value.decode("utf-8")
    if isinstance(value, str) and value.startswith(_JSON_PREFIX):
        return json.loads(value[len(_JSON_PREFIX):])
    if isinstance(value, np.generic):
        return value.item()
    return value


def _as_storable(name: str, value: Any) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind in "US" or (arr.dtype == object and arr.size and isinstance(arr.flat[0], str)):
        return np.asarray(arr, dtype=object).astype(_STR)
    if arr.dtype == object:
        raise ArtefactError(f"dataset {name!r}: cannot store an object array")
    return arr


def _dataset_options(arr: np.ndarray, compress: bool | None) -> dict[str, Any]:
    is_image_stack = arr.dtype == np.uint8 and arr.ndim >= 2 and arr.size >= 4096
    if compress is None:
        compress = is_image_stack or (arr.nbytes >= (1 << 20) and arr.dtype.kind in "biuf")
    if not compress or arr.ndim == 0 or arr.size == 0:
        return {}
    if is_image_stack and arr.ndim >= 3:
        chunks = (1, *arr.shape[1:])  # one image per chunk: random access to any face is cheap
    else:
        chunks = True
    return {"compression": "gzip", "compression_opts": 4, "shuffle": True, "chunks": chunks}


def write_artefact(
    path: str | os.PathLike,
    schema: Schema,
    arrays: Mapping[str, Any],
    *,
    schema_version: int = 1,
    attrs: Mapping[str, Any] | None = None,
    units: Mapping[str, str] | None = None,
    array_attrs: Mapping[str, Mapping[str, Any]] | None = None,
    config: Mapping[str, Any] | str | None = None,
    seed: int | None = None,
    inputs: Iterable[str | os.PathLike | Mapping[str, str]] = (),
    compress: bool | None = None,
) -> Path:
    """Write an artefact atomically.

    Parameters
    ----------
    path : path-like
        Destination ``.h5`` file; its folder is created.
    schema : ArtefactKind or str
        The registry entry (``ARTEFACTS["dataset"]``: its schema and version are written), or a
        bare schema name such as ``"emoreact.dataset"`` with ``schema_version``.
    arrays : mapping of str to array-like
        Datasets by ``/``-separated name. Lists of ``str`` become UTF-8 string datasets.
    schema_version : int
    attrs : mapping, optional
        Extra root attributes (str, numbers, bools, numeric lists; dicts and mixed lists go as JSON).
    units : mapping of str to str, optional
        ``units`` attribute per dataset name, e.g. ``{"landmarks": "px"}``.
    array_attrs : mapping of str to mapping, optional
        Other per-dataset attributes.
    config : mapping or str, optional
        The resolved configuration (a dict is serialised to TOML text).
    seed : int, optional
    inputs : iterable
        Paths of the artefacts it was made from (hashed here) or ready ``input_record`` dicts.
    compress : bool, optional
        Force gzip on (True) or off (False) for every dataset; default: images and arrays >= 1 MiB.

    Returns
    -------
    Path
        The final path.
    """
    schema, schema_version = _schema(schema, schema_version)
    final = Path(path)
    partial = final.with_name(final.name + ".partial")
    from . import __version__

    records = [dict(r) if isinstance(r, Mapping) else input_record(r) for r in inputs]
    check_destination(final, schema, records)
    config_text = config if isinstance(config, str) else dumps_toml(config or {})
    reserved = set(_ROOT_KEYS) & set(attrs or {})
    if reserved:
        raise ArtefactError(f"{final}: attrs may not override reserved keys {sorted(reserved)}")
    unknown = set(units or {}) - set(arrays)
    if unknown:
        raise ArtefactError(f"{final}: units given for unknown datasets {sorted(unknown)}")
    with _interrupts_held() as checkpoint:
        try:
            # the whole file in memory first: HDF5 never writes to the disk, so a full disk or a
            # file-size limit is a plain OSError below, not a damaged HDF5 state that crashes later
            with h5py.File(str(partial), "w", driver="core", backing_store=False,
                           block_size=1 << 20, track_order=True) as f:
                f.attrs["schema"] = schema
                f.attrs["schema_version"] = int(schema_version)
                f.attrs["emoreact_version"] = __version__
                f.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat(
                    timespec="seconds")
                f.attrs["config"] = config_text
                f.attrs["seed"] = -1 if seed is None else int(seed)
                f.attrs["inputs"] = json.dumps(records)
                for key, value in (attrs or {}).items():
                    f.attrs[key] = _encode_attr(value)
                for name, value in arrays.items():
                    checkpoint()
                    arr = _as_storable(name, value)
                    ds = f.create_dataset(name, data=arr, **_dataset_options(arr, compress))
                    if units and name in units:
                        ds.attrs["units"] = units[name]
                    for key, val in ((array_attrs or {}).get(name) or {}).items():
                        ds.attrs[key] = _encode_attr(val)
                f.flush()
                image = f.id.get_file_image()
        except MemoryError:
            raise ResourceError(f"{final}: not enough memory to build the artefact "
                                f"({_gib(_payload_bytes(arrays))} of arrays)") from None
        checkpoint()
        _write_file(final, partial, image, checkpoint)
    return final


def _payload_bytes(arrays: Mapping[str, Any]) -> int:
    return int(sum(getattr(v, "nbytes", 0) for v in arrays.values()))


def _gib(n: float) -> str:
    return f"{n / 2**30:.2f} GiB" if n >= 2**28 else f"{n / 2**20:.1f} MiB"


#: errno values that mean "the machine has no room for it" (a ResourceError, not a bug)
_NO_ROOM = {errno.ENOSPC: "no space left on the device", errno.EDQUOT: "disk quota exceeded",
            errno.EFBIG: "file too large for the file-size limit (ulimit -f)"}


def os_error_cause(exc: OSError) -> str:
    """The cause of an OSError in words ("no space left on the device", "Permission denied")."""
    return _NO_ROOM.get(exc.errno) or exc.strerror or str(exc)


def describe_os_error(path: str | os.PathLike, exc: OSError) -> str:
    """One line for an OSError met while writing ``path``: the file and the cause."""
    return f"{path}: cannot write it: {os_error_cause(exc)}"


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write a file that is not an HDF5 artefact (an encoded PNG, ...) the way artefacts are
    written: ``path.partial`` fsynced and renamed, Ctrl-C held, a full disk one
    :class:`~.errors.ResourceError`; the old file stays unless the new one is complete."""
    final = Path(path)
    with _interrupts_held() as checkpoint:
        _write_file(final, final.with_name(final.name + ".partial"), data, checkpoint)
    return final


def _write_file(final: Path, partial: Path, image: bytes, checkpoint: Callable[[], None]) -> None:
    """``image`` to ``partial`` (fsynced), then renamed over ``final``; on any failure or interrupt
    the partial file is removed and ``final`` is left as it was."""
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        view = memoryview(image)
        with open(partial, "wb") as fh:
            for start in range(0, len(view), 1 << 22):
                fh.write(view[start:start + (1 << 22)])
                checkpoint()
            fh.flush()
            os.fsync(fh.fileno())
        checkpoint()
        os.replace(partial, final)
    except OSError as exc:
        _remove(partial)
        kind = ResourceError if exc.errno in _NO_ROOM else ArtefactError
        raise kind(describe_os_error(final, exc) + "; the previous file, if any, is unchanged") \
            from None
    except BaseException:
        _remove(partial)
        raise


def _remove(path: Path) -> None:
    try:
        path.unlink(missing_ok=True)
    except OSError:
        pass


@contextmanager
def _interrupts_held() -> Iterator[Callable[[], None]]:
    """Hold SIGINT while an artefact is built and written (main thread only).

    Yields a ``checkpoint()`` to call at safe points: after a Ctrl-C it hands the interrupt to
    the previous handler (Python's raises :class:`KeyboardInterrupt`), so the interrupt never
    lands inside h5py's C callbacks or destructors, where it used to be printed and swallowed
    while the run went on. An interrupt after the last checkpoint is handed on at the end.
    """
    previous = signal.getsignal(signal.SIGINT) \
        if threading.current_thread() is threading.main_thread() else None
    if not callable(previous):  # another thread, SIG_IGN or SIG_DFL: nothing to hold
        yield lambda: None
        return
    pending: list[int] = []

    def hold(signum: int, frame: Any) -> None:
        pending.append(signum)

    def checkpoint() -> None:
        if pending:
            pending.clear()
            previous(signal.SIGINT, None)

    signal.signal(signal.SIGINT, hold)
    try:
        yield checkpoint
    finally:
        signal.signal(signal.SIGINT, previous)
    checkpoint()


def check_destination(path: str | os.PathLike, schema: Schema | None,
                      inputs: Iterable[str | os.PathLike | Mapping[str, str]] = ()) -> Path:
    """Refuse to write an artefact of ``schema`` at ``path`` when that would destroy another file.

    Called by :func:`write_artefact` and, before any work, by the stage commands.

    Parameters
    ----------
    path : path-like
        Where the artefact would go.
    schema : ArtefactKind, str or None
        Its kind; an existing file there must be an artefact of the same ``schema`` (an older
        version of it may be replaced). None skips the kind check.
    inputs : iterable of path or input record
        The files the artefact is made from: none of them may be ``path`` (by ``os.path.samefile``
        or, for a file not yet there, by resolved path).

    Raises
    ------
    ArtefactError
        ``path`` is an input of the same run, a folder, or an existing file of another kind
        (the message names both).
    ResourceError
        The folder ``path`` would go in cannot be created or written.
    """
    final = Path(path)
    name, _ = _schema(schema, None)
    for item in inputs:
        src = Path(item["path"] if isinstance(item, Mapping) else item)
        if _same_file(final, src):
            raise ArtefactError(f"{final}: refusing to write {_kind_name(name)} over its own "
                                f"input {src}; choose another output path")
    if final.is_dir():
        raise ArtefactError(f"{final}: is a folder; an artefact path must name a file")
    if final.exists() and name is not None:
        found, what = _existing_schema(final)
        if found != name and what != "an empty file":
            raise ArtefactError(f"{final}: holds {what}; refusing to replace it with "
                                f"{_kind_name(name)} (choose another output path, or remove "
                                "the file)")
    folder = final.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise ArtefactError(f"{final}: cannot write it: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ResourceError(f"{final}: cannot write it: folder {folder} is not writable")
    return final


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def _kind_name(schema: str | None) -> str:
    for kind in ARTEFACTS.values():
        if kind.schema == schema:
            return f"the {kind.summary} ({kind.file})"
    return "the artefact" if schema is None else f"an artefact of schema {schema!r}"


def _existing_schema(path: Path) -> tuple[str | None, str]:
    """``(schema, description)`` of the file at ``path``; schema None when it is no artefact."""
    try:
        if path.stat().st_size == 0:
            return None, "an empty file"
        if not h5py.is_hdf5(path):
            return None, "a file that is not an HDF5 artefact"
        with h5py.File(path, "r") as f:
            found = _decode_attr(f.attrs.get("schema", ""))
    except (OSError, KeyError, RuntimeError, ValueError):  # a damaged header: h5py's many types
        return None, "a file that is not a readable HDF5 artefact"
    if isinstance(found, str) and found:
        return found, _kind_name(found)
    return None, "an HDF5 file that is not an emoreact artefact"


# ------------------------------------------------------------------------------------------ read


def _open(path: Path, kind: Schema | None = None) -> h5py.File:
    if not path.exists():
        if isinstance(kind, ArtefactKind):
            raise ArtefactError(kind.missing(path))
        raise ArtefactError(f"{path}: no such artefact")
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise ArtefactError(f"{path}: not a readable HDF5 artefact ({exc})") from None


def _int_attr(path: Path, f: h5py.File, key: str, default: int) -> int:
    value = _decode_attr(f.attrs.get(key, default))
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ArtefactError(f"{path}: damaged {key!r} attribute (not an integer: {value!r})")
    return int(value)


def _check_schema(path: Path, f: h5py.File, schema: str | None, schema_version: int | None) -> None:
    attrs = _damaged(path, "its root attributes", lambda: f.attrs)  # a damaged root header
    try:
        found = _decode_attr(attrs.get("schema", ""))
    except (OSError, UnicodeDecodeError, ValueError):
        found = None
    if not isinstance(found, str):
        raise ArtefactError(f"{path}: not an emoreact artefact (its 'schema' attribute is not a "
                            "string)")
    if not found:
        raise ArtefactError(f"{path}: not an emoreact artefact (no 'schema' attribute)")
    if schema is not None and found != schema:
        raise ArtefactError(f"{path}: expected schema {schema!r}, found {found!r}")
    version = _int_attr(path, f, "schema_version", -1)
    if schema_version is not None and version != schema_version:
        raise ArtefactError(
            f"{path}: expected {found} schema_version {schema_version}, found {version}"
        )


def _header(path: Path, f: h5py.File) -> dict[str, Any]:
    a = f.attrs
    try:
        inputs = json.loads(_decode_attr(a.get("inputs", "[]")))
        if not isinstance(inputs, list) or not all(isinstance(r, dict) for r in inputs):
            raise ValueError
        head = {
            "schema": _decode_attr(a["schema"]),
            "schema_version": _int_attr(path, f, "schema_version", -1),
            "emoreact_version": _decode_attr(a.get("emoreact_version", "")),
            "created": _decode_attr(a.get("created", "")),
            "config": _decode_attr(a.get("config", "")),
            "seed": _int_attr(path, f, "seed", -1),
            "inputs": inputs,
            "attrs": {k: _decode_attr(v) for k, v in a.items() if k not in _ROOT_KEYS},
        }
    except (TypeError, ValueError, KeyError, OSError, RuntimeError):  # JSONDecodeError: ValueError
        raise ArtefactError(f"{path}: damaged root attributes (inputs, config or the like)") \
            from None
    if not isinstance(head["config"], str):
        raise ArtefactError(f"{path}: damaged 'config' attribute (not text)")
    head["seed"] = None if head["seed"] < 0 else head["seed"]
    return head


def _read_dataset(ds: h5py.Dataset, index: Any = ()) -> np.ndarray:
    if isinstance(index, tuple) and index == ():
        # a damaged or hostile header may declare terabytes: refuse before allocating them
        from .settings import check_memory

        check_memory(int(ds.size) * max(int(ds.dtype.itemsize), 1),
                     f"{ds.file.filename}: dataset {ds.name.lstrip('/')!r} of shape {ds.shape}")
    if h5py.check_string_dtype(ds.dtype) is not None:
        return ds.asstr()[index] if index != () else np.asarray(ds.asstr()[()], dtype=str)
    return ds[index]


def _walk(f: h5py.File) -> list[str]:
    names: list[str] = []
    f.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
    return names


def read_header(path: str | os.PathLike, schema: Schema | None = None,
                schema_version: int | None = None) -> dict[str, Any]:
    """Root attributes of an artefact without loading its arrays (checks schema if given)."""
    p = Path(path)
    kind = schema
    schema, schema_version = _schema(schema, schema_version)
    with _open(p, kind) as f:
        _check_schema(p, f, schema, schema_version)
        return _header(p, f)


def read_artefact(
    path: str | os.PathLike,
    schema: Schema | None,
    schema_version: int | None = 1,
    *,
    names: Iterable[str] | None = None,
) -> Artefact:
    """Read an artefact into memory, checking its schema.

    Parameters
    ----------
    path : path-like
    schema : ArtefactKind, str or None
        Expected kind (its schema and version; a missing file's error names the command that
        makes it) or bare ``schema`` name; None accepts any (for inspection tools).
    schema_version : int or None
        Expected version with a bare name; None accepts any.
    names : iterable of str, optional
        Load only these datasets (default: all).

    Raises
    ------
    ArtefactError
        Missing file, not HDF5, wrong schema or version (the message names file, expected, found).
    """
    p = Path(path)
    kind = schema
    schema, schema_version = _schema(schema, schema_version)
    with _open(p, kind) as f:
        _check_schema(p, f, schema, schema_version)
        head = _header(p, f)
        wanted = _damaged(p, "its list of datasets", lambda: _walk(f)) if names is None \
            else list(names)
        arrays: dict[str, np.ndarray] = {}
        array_attrs: dict[str, dict[str, Any]] = {}
        for name in wanted:
            obj = _damaged(p, f"dataset {name!r}", lambda: f.get(name))
            if not isinstance(obj, h5py.Dataset):
                raise ArtefactError(f"{p}: has no dataset {name!r} (schema {head['schema']})")
            arrays[name] = _damaged(p, f"dataset {name!r}", lambda: _read_dataset(obj))
            attrs = _damaged(p, f"dataset {name!r}'s attributes",
                             lambda: {k: _decode_attr(v) for k, v in obj.attrs.items()})
            if attrs:
                array_attrs[name] = attrs
    return Artefact(path=p, arrays=arrays, array_attrs=array_attrs, **head)


def _damaged(path: Path, what: str, read: Callable[[], Any]) -> Any:
    """``read()``, with h5py's errors for a damaged file (a truncated or overwritten object
    header, a bad checksum, a chunk that no longer inflates) as one :class:`ArtefactError`.

    HDF5 reports such damage as OSError (data), KeyError (a link whose object header cannot be
    opened), RuntimeError (``visititems`` over a broken group) or ValueError/UnicodeDecodeError
    (an attribute that no longer decodes)."""
    try:
        return read()
    except (OSError, KeyError, RuntimeError, ValueError, UnicodeDecodeError) as exc:
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ArtefactError(f"{path}: {what} cannot be read, the file is damaged ({text})") \
            from None


def check_values(art: Artefact, names: Iterable[str] | None = None, *,
                 allow_nan: Iterable[str] = (), positive: Iterable[str] = (),
                 text: Iterable[str] | None = None,
                 bound: tuple[Iterable[str], float] | None = None) -> Artefact:
    """Check that the numbers a loader read are finite (and positive where they must be).

    One check for every loader (AAM, emotion model, trajectory library, data set, ...): a
    hand-edited or damaged artefact with an inf weight or a zero ``x_std`` is refused when it is
    read, instead of giving nonsense results or a misleading error several stages later.

    Parameters
    ----------
    art : Artefact
        As :func:`read_artefact` returned it.
    names : iterable of str, optional
        The datasets to check (default: every numeric dataset read, except
        :data:`VOLATILE_ARRAYS`). Integer and boolean datasets are always finite.
    allow_nan : iterable of str
        Names or ``fnmatch`` patterns (``"demo/*/tags"``, ``"curve/*"``) of datasets where NaN
        means "no value" (inf is still refused).
    positive : iterable of str
        Datasets whose every value must be > 0 (e.g. the network's input ``x_std``, a divisor).
    text : iterable of str, optional
        Names or ``fnmatch`` patterns of the datasets that hold text (``"joint_names"``). Given,
        every dataset read is checked for its kind, whatever ``names`` says: these must be
        strings and every other one numbers (a damaged or hand-edited file with text where a
        loader expects numbers, or the reverse, is refused here instead of failing inside
        numpy). None (the default) skips the kind check.
    bound : (iterable of str, float), optional
        ``(patterns, limit)``: the datasets matching ``patterns`` must hold values of magnitude
        at most ``limit`` (a network weight of 3e38 is finite but no trained network's; it would
        overflow in the first product instead of being refused here).

    Returns
    -------
    Artefact
        ``art``, for chaining.

    Raises
    ------
    ArtefactError
        Naming the file, the dataset, how many values are bad and the first bad index.
    """
    nan_ok = tuple(allow_nan)
    must_be_positive = set(positive)
    if text is not None:
        patterns = tuple(text)
        for name, arr in art.arrays.items():
            kind = np.asarray(arr).dtype.kind
            if any(fnmatch.fnmatchcase(name, p) for p in patterns):
                if kind not in "USO":
                    raise ArtefactError(f"{art.path}: dataset {name!r} should hold text, holds "
                                        f"{np.asarray(arr).dtype}; the artefact is damaged: "
                                        "remake it")
            elif kind not in "biuf":
                raise ArtefactError(f"{art.path}: dataset {name!r} should hold numbers, holds "
                                    f"{np.asarray(arr).dtype}; the artefact is damaged: remake it")
    wanted = [n for n in art.arrays if n not in VOLATILE_ARRAYS] if names is None else list(names)
    for name in [*wanted, *sorted(must_be_positive - set(wanted))]:
        arr = np.asarray(art[name])
        if arr.dtype.kind not in "fc" and name not in must_be_positive:
            continue
        if arr.dtype.kind not in "biufc":
            raise ArtefactError(f"{art.path}: dataset {name!r} is not numeric ({arr.dtype})")
        if any(fnmatch.fnmatchcase(name, p) for p in nan_ok):
            bad = np.isinf(arr)
            what = "inf"
        else:
            bad = ~np.isfinite(arr)
            what = "NaN or inf"
        if name in must_be_positive:
            with np.errstate(invalid="ignore"):
                bad = bad | ~(arr > 0)
            what += " or values <= 0"
        if bound is not None and any(fnmatch.fnmatchcase(name, p) for p in bound[0]):
            with np.errstate(invalid="ignore"):
                bad = bad | (np.abs(arr) > bound[1])
            what += f" or values beyond +-{bound[1]:g}"
        if bad.any():
            first = tuple(int(i) for i in np.argwhere(bad)[0])
            raise ArtefactError(f"{art.path}: dataset {name!r} holds {what} ({int(bad.sum())} of "
                                f"{arr.size}, first at index {first or '()'}); the artefact is "
                                "damaged: remake it")
    return art


class ArtefactReader:
    """An open artefact for row-wise reads of large stacks; use through :func:`open_artefact`."""

    def __init__(self, path: Path, f: h5py.File):
        self.path = path
        self._f = f
        head = _header(path, f)
        self.schema = head["schema"]
        self.schema_version = head["schema_version"]
        self.attrs = head["attrs"]
        self.config = head["config"]
        self.seed = head["seed"]
        self.inputs = head["inputs"]

    def names(self) -> list[str]:
        return _damaged(self.path, "its list of datasets", lambda: _walk(self._f))

    def _ds(self, name: str) -> h5py.Dataset:
        obj = _damaged(self.path, f"dataset {name!r}", lambda: self._f.get(name))
        if not isinstance(obj, h5py.Dataset):
            raise ArtefactError(f"{self.path}: has no dataset {name!r} (schema {self.schema})")
        return obj

    def shape(self, name: str) -> tuple[int, ...]:
        return tuple(self._ds(name).shape)

    def units(self, name: str) -> str | None:
        u = self._ds(name).attrs.get("units")
        return None if u is None else _decode_attr(u)

    def read(self, name: str, index: Any = ()) -> np.ndarray:
        """Read dataset ``name``, or the rows ``index`` (a slice or sorted int array) of it."""
        ds = self._ds(name)
        return _damaged(self.path, f"dataset {name!r}", lambda: _read_dataset(ds, index))


class _ReaderContext:
    def __init__(self, path: Path, schema: Schema | None, schema_version: int | None):
        self._kind = schema
        self._path = path
        self._schema, self._version = _schema(schema, schema_version)
        self._f: h5py.File | None = None

    def __enter__(self) -> ArtefactReader:
        self._f = _open(self._path, self._kind)
        try:
            _check_schema(self._path, self._f, self._schema, self._version)
        except BaseException:
            self._f.close()
            raise
        return ArtefactReader(self._path, self._f)

    def __exit__(self, *exc: Any) -> None:
        if self._f is not None:
            self._f.close()


def open_artefact(path: str | os.PathLike, schema: Schema | None,
                  schema_version: int | None = 1) -> _ReaderContext:
    """Open an artefact for lazy reads: ``with open_artefact(p, "emoreact.dataset") as art: ...``."""
    return _ReaderContext(Path(path), schema, schema_version)


def is_current(
    path: str | os.PathLike,
    schema: Schema,
    config: Mapping[str, Any] | str,
    inputs: Iterable[str | os.PathLike] = (),
    seed: int | None = None,
    schema_version: int = 1,
) -> bool:
    """True when ``path`` exists, has this schema, and was made from the same config, seed and
    input files (by SHA-256) — so a resumed run may skip the stage."""
    p = Path(path)
    if not p.is_file():
        return False
    schema, schema_version = _schema(schema, schema_version)
    try:
        head = read_header(p, schema, schema_version)
    except ArtefactError:
        return False
    config_text = config if isinstance(config, str) else dumps_toml(config)
    if head["config"] != config_text or head["seed"] != seed:
        return False
    try:
        wanted = [input_record(i) for i in inputs]
    except ArtefactError:
        return False
    return [r.get("sha256") for r in head["inputs"]] == [w["sha256"] for w in wanted]


# ------------------------------------------------------------------------------------ comparison

#: root/stage attributes that hold wall-clock times, dates or machine paths: the only fields two
#: runs with the same inputs, config and seed may differ in
VOLATILE_ATTRS = frozenset({"created", "inputs", "robot", "build_seconds", "ms_median", "seconds",
                            "train_seconds", "fit_seconds", "final_fit_seconds",
                            "perception_seconds", "perception_fps", "plan_seconds", "frames_per_s",
                            "video", "models"})
#: arrays that hold wall-clock measurements (features.h5's per-face fit and detection times, the
#: training curve's clock, the FK study's fit times)
VOLATILE_ARRAYS = frozenset({"time_ms", "detect_ms", "curve/time_s", "evaluation/fit_seconds"})


def _stable(v: Any, floats: bool = True) -> Any:
    if isinstance(v, dict):
        return {k: _stable(x, floats) for k, x in v.items() if k not in VOLATILE_ATTRS}
    if isinstance(v, (list, tuple)):
        return [_stable(x, floats) for x in v]
    if isinstance(v, np.ndarray):
        return _stable(v.tolist(), floats)
    if isinstance(v, np.generic):
        v = v.item()
    if not floats and isinstance(v, float):
        return "<float>"
    return v


def artefact_differences(a: str | os.PathLike, b: str | os.PathLike, *,
                         floats: bool = True) -> list[str]:
    """What differs between two artefacts, bit for bit, apart from the volatile fields
    (:data:`VOLATILE_ATTRS`, :data:`VOLATILE_ARRAYS`); an empty list means identical.

    Every array is compared by dtype, shape and bytes; every root attribute (the stored config
    text included) by value. With ``floats=False`` the floating-point content is compared by
    dtype and shape only (float arrays, and float values inside attributes): what must still
    match when two machines whose CPUs round sums differently build the same artefact (numpy,
    OpenBLAS and OpenCV pick their SIMD kernels by CPU, so the last bits of a build differ
    between, e.g., an AVX-512 and an AVX2 machine, and a PCA or a trained network can then
    differ by more than rounding while doing the same work).
    """
    ra, rb = read_artefact(a, None, None), read_artefact(b, None, None)
    out: list[str] = []
    for name in sorted((set(ra.arrays) | set(rb.arrays)) - VOLATILE_ARRAYS):
        if name not in ra.arrays or name not in rb.arrays:
            out.append(f"array {name}: only in {'b' if name not in ra.arrays else 'a'}")
            continue
        x, y = np.asarray(ra[name]), np.asarray(rb[name])
        if x.dtype != y.dtype or x.shape != y.shape:
            out.append(f"array {name}: {x.dtype}{x.shape} vs {y.dtype}{y.shape}")
        elif (floats or x.dtype.kind not in "fc") and x.tobytes() != y.tobytes():
            out.append(f"array {name}: values differ")
    ha, hb = read_header(a), read_header(b)
    for key in sorted(set(ha) | set(hb)):
        if key in VOLATILE_ATTRS:
            continue
        if _stable(ha.get(key), floats) != _stable(hb.get(key), floats):
            out.append(f"attribute {key} differs")
    return out
