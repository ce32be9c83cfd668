"""ROS 2 bags in MCAP storage, written and read with ``rosbags``.

The ``metadata.yaml`` is rosbag2 format version 8: version 9 (Jazzy) writes the QoS profiles as a
YAML list, which Humble's ``ros2 bag info/play`` cannot parse (ros2/rosbag2 #2013), while every
distribution from Humble on reads version 8.

A ROS 2 bag is a folder: ``<name>/metadata.yaml`` and ``<name>/<name>.mcap``. :meth:`RosBag.write`
builds it as ``<parent>/.<name>.partial/<name>`` and renames it into place, so an interrupted
write leaves no folder that looks like a finished bag; an existing bag of that name is replaced,
anything else there is refused. The bag's bytes depend only on its messages, its custom data,
its name and the rosbags version (no wall-clock time is stored), so the same seed gives the
same bag.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ConfigError, InputError
from ._messages import typestore

__all__ = ["BagMessage", "RosBag", "bag_custom_data", "read_bag"]

_BAG_FILES = (".mcap", ".db3", ".yaml", ".zstd")  # what a rosbag2 folder holds


@dataclass(frozen=True)
class BagMessage:
    """One message of a bag.

    Attributes
    ----------
    topic : str
    msgtype : str
        E.g. ``"trajectory_msgs/msg/JointTrajectory"``.
    time_ns : int
        Log time, ns (emoreact: the video's clock, 0 at its first frame).
    message : object
        A rosbags message object of ``msgtype``.
    """

    topic: str
    msgtype: str
    time_ns: int
    message: Any


@dataclass
class RosBag:
    """The messages of one bag, in memory, ready to write.

    Attributes
    ----------
    messages : list of BagMessage
        Written in log-time order (topics in first-appearance order at equal times).
    custom_data : dict of str to str
        ``metadata.yaml``'s ``custom_data`` (what the bag was made from).
    """

    messages: list[BagMessage]
    custom_data: dict[str, str] = field(default_factory=dict)

    @property
    def topics(self) -> dict[str, tuple[str, int]]:
        """``{topic: (msgtype, message count)}`` in first-appearance order."""
        out: dict[str, tuple[str, int]] = {}
        for m in self.messages:
            kind, count = out.get(m.topic, (m.msgtype, 0))
            out[m.topic] = (kind, count + 1)
        return out

    def summary(self) -> str:
        """One line: the topics and their message counts."""
        return ", ".join(f"{t} {n}× {k.rsplit('/', 1)[-1]}" for t, (k, n) in self.topics.items())

    def write(self, path: str | Path) -> Path:
        """Write the bag folder ``path`` (MCAP storage); returns ``path``.

        Raises
        ------
        ConfigError
            ``path`` is a file, or a folder that is not a ROS 2 bag.
        """
        from rosbags.rosbag2 import StoragePlugin, Writer

        path = Path(path)
        _check_target(path)
        order = {t: k for k, t in enumerate(self.topics)}
        messages = sorted(self.messages, key=lambda m: (m.time_ns, order[m.topic]))
        path.parent.mkdir(parents=True, exist_ok=True)
        work = path.parent / f".{path.name}.partial"
        shutil.rmtree(work, ignore_errors=True)
        work.mkdir()
        staged = work / path.name  # the storage file is named after its folder: build it named
        store = typestore()
        try:
            with Writer(staged, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
                for key, value in self.custom_data.items():
                    writer.set_custom_data(key, str(value))
                conns = {}
                for topic, (kind, _) in self.topics.items():
                    conns[topic] = writer.add_connection(topic, kind, typestore=store)
                for m in messages:
                    writer.write(conns[m.topic], int(m.time_ns),
                                 store.serialize_cdr(m.message, m.msgtype))
            old = path.parent / f".{path.name}.old"
            if path.exists():
                shutil.rmtree(old, ignore_errors=True)
                path.rename(old)
            staged.rename(path)
            shutil.rmtree(old, ignore_errors=True)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        return path


def _check_target(path: Path) -> None:
    """A bag may replace only a bag: refuse a file or a folder holding anything else."""
    if path.is_file():
        raise ConfigError(f"{path}: a ROS 2 bag is a folder; this is a file")
    if path.is_dir():
        entries = list(path.iterdir())
        if entries and not ((path / "metadata.yaml").is_file() and all(
                e.is_file() and e.suffix in _BAG_FILES for e in entries)):
            raise ConfigError(f"{path}: exists and is not a ROS 2 bag; not overwriting it")


def read_bag(path: str | Path, topics: Iterable[str] | None = None
             ) -> dict[str, list[tuple[int, Any]]]:
    """Every message of a bag, by topic: ``{topic: [(log time ns, message), ...]}`` in log-time
    order (rosbags' reader; the message types come from the bag itself).

    Raises
    ------
    InputError
        Not a readable ROS 2 bag.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError

    wanted = None if topics is None else set(topics)
    out: dict[str, list[tuple[int, Any]]] = {}
    try:
        with AnyReader([Path(path)], default_typestore=typestore()) as reader:
            conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
            for conn, t, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                out.setdefault(conn.topic, []).append((int(t), msg))
    except (AnyReaderError, ReaderError, OSError) as exc:  # no metadata.yaml: FileNotFoundError
        raise InputError(f"{path}: not a readable ROS 2 bag ({exc})") from None
    return out


def bag_custom_data(path: str | Path) -> dict[str, str]:
    """``custom_data`` of a bag's ``metadata.yaml`` (``{}`` when it has none).

    Raises
    ------
    InputError
        No readable ``metadata.yaml`` in ``path``.
    """
    from ruamel.yaml import YAML, YAMLError

    meta = Path(path) / "metadata.yaml"
    try:
        meta_text = meta.read_text(encoding="utf-8")
        info = YAML(typ="safe").load(meta_text)["rosbag2_bagfile_information"]
    except (OSError, YAMLError, KeyError, TypeError) as exc:
        raise InputError(f"{path}: not a readable ROS 2 bag ({exc})") from None
    return {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}
