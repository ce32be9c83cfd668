"""The one module that reads and writes emoreact's HDF5 artefacts.

Every artefact is an HDF5 file with these root attributes (the kinds, their files, schemas and
making commands are listed in :mod:`.registry` and the README's "Architecture" section):

``schema``          e.g. ``"emoreact.dataset"``
``schema_version``  int; readers refuse other versions
``emoreact_version``, ``created`` (ISO 8601 UTC), ``seed``
``config``          the resolved TOML text that shaped it
``inputs``          JSON list of ``{"path": ..., "sha256": ...}`` of the artefacts it was made from

Arrays are addressed by ``/``-separated names (``"scale0/shape_modes"``); a dataset's unit goes in
its ``units`` attribute. Writes are atomic: ``name.h5.partial`` is written, flushed and fsynced, then
``os.replace``-d over ``name.h5``, so an interrupted run never leaves a file that looks complete.
uint8 image stacks are stored gzip-compressed and chunked one image per chunk.

Stages never open HDF5 by hand: they call :func:`write_artefact`, :func:`read_artefact`,
:func:`open_artefact` (row-wise reads of large stacks) and :func:`is_current` (resume support).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .config import dumps_toml
from .errors import ArtefactError
from .registry import ARTEFACTS, ArtefactKind

__all__ = [
    "ARTEFACTS",
    "VOLATILE_ARRAYS",
    "VOLATILE_ATTRS",
    "Artefact",
    "ArtefactKind",
    "ArtefactReader",
    "artefact_differences",
    "file_sha256",
    "input_record",
    "is_current",
    "open_artefact",
    "read_artefact",
    "read_header",
    "write_artefact",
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
    final.parent.mkdir(parents=True, exist_ok=True)
    partial = final.with_name(final.name + ".partial")
    from . import __version__

    records = [dict(r) if isinstance(r, Mapping) else input_record(r) for r in inputs]
    config_text = config if isinstance(config, str) else dumps_toml(config or {})
    reserved = set(_ROOT_KEYS) & set(attrs or {})
    if reserved:
        raise ArtefactError(f"{final}: attrs may not override reserved keys {sorted(reserved)}")
    try:
        with h5py.File(partial, "w", track_order=True) as f:
            f.attrs["schema"] = schema
            f.attrs["schema_version"] = int(schema_version)
            f.attrs["emoreact_version"] = __version__
            f.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
            f.attrs["config"] = config_text
            f.attrs["seed"] = -1 if seed is None else int(seed)
            f.attrs["inputs"] = json.dumps(records)
            for key, value in (attrs or {}).items():
                f.attrs[key] = _encode_attr(value)
            for name, value in arrays.items():
                arr = _as_storable(name, value)
                ds = f.create_dataset(name, data=arr, **_dataset_options(arr, compress))
                if units and name in units:
                    ds.attrs["units"] = units[name]
                for key, val in ((array_attrs or {}).get(name) or {}).items():
                    ds.attrs[key] = _encode_attr(val)
            unknown = set(units or {}) - set(arrays)
            if unknown:
                raise ArtefactError(f"{final}: units given for unknown datasets {sorted(unknown)}")
            f.flush()
        with open(partial, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(partial, final)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    return final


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


def _check_schema(path: Path, f: h5py.File, schema: str | None, schema_version: int | None) -> None:
    found = _decode_attr(f.attrs.get("schema", ""))
    if not found:
        raise ArtefactError(f"{path}: not an emoreact artefact (no 'schema' attribute)")
    if schema is not None and found != schema:
        raise ArtefactError(f"{path}: expected schema {schema!r}, found {found!r}")
    version = int(f.attrs.get("schema_version", -1))
    if schema_version is not None and version != schema_version:
        raise ArtefactError(
            f"{path}: expected {found} schema_version {schema_version}, found {version}"
        )


def _header(path: Path, f: h5py.File) -> dict[str, Any]:
    a = f.attrs
    try:
        inputs = json.loads(_decode_attr(a.get("inputs", "[]")))
    except json.JSONDecodeError:
        raise ArtefactError(f"{path}: damaged 'inputs' attribute") from None
    seed = int(a.get("seed", -1))
    return {
        "schema": _decode_attr(a["schema"]),
        "schema_version": int(a["schema_version"]),
        "emoreact_version": _decode_attr(a.get("emoreact_version", "")),
        "created": _decode_attr(a.get("created", "")),
        "config": _decode_attr(a.get("config", "")),
        "seed": None if seed < 0 else seed,
        "inputs": inputs,
        "attrs": {k: _decode_attr(v) for k, v in a.items() if k not in _ROOT_KEYS},
    }


def _read_dataset(ds: h5py.Dataset, index: Any = ()) -> np.ndarray:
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
        wanted = _walk(f) if names is None else list(names)
        arrays: dict[str, np.ndarray] = {}
        array_attrs: dict[str, dict[str, Any]] = {}
        for name in wanted:
            obj = f.get(name)
            if not isinstance(obj, h5py.Dataset):
                raise ArtefactError(f"{p}: has no dataset {name!r} (schema {head['schema']})")
            arrays[name] = _read_dataset(obj)
            if obj.attrs:
                array_attrs[name] = {k: _decode_attr(v) for k, v in obj.attrs.items()}
    return Artefact(path=p, arrays=arrays, array_attrs=array_attrs, **head)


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
        return _walk(self._f)

    def _ds(self, name: str) -> h5py.Dataset:
        obj = self._f.get(name)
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
        return _read_dataset(self._ds(name), index)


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


def _stable(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _stable(x) for k, x in v.items() if k not in VOLATILE_ATTRS}
    if isinstance(v, (list, tuple)):
        return [_stable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _stable(v.tolist())
    if isinstance(v, np.generic):
        return v.item()
    return v


def artefact_differences(a: str | os.PathLike, b: str | os.PathLike) -> list[str]:
    """What differs between two artefacts, bit for bit, apart from the volatile fields
    (:data:`VOLATILE_ATTRS`, :data:`VOLATILE_ARRAYS`); an empty list means identical.

    Every array is compared by dtype, shape and bytes; every root attribute (the stored config
    text included) by value.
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
        elif x.tobytes() != y.tobytes():
            out.append(f"array {name}: values differ")
    ha, hb = read_header(a), read_header(b)
    for key in sorted(set(ha) | set(hb)):
        if key in VOLATILE_ATTRS:
            continue
        if _stable(ha.get(key)) != _stable(hb.get(key)):
            out.append(f"attribute {key} differs")
    return out
