"""Frames of a video file or of a folder of images, with their own frame rate.

OpenCV's ``VideoCapture`` decodes the container (mp4, avi, mkv, ... whatever its FFmpeg build
reads); a folder is read as its image files in natural name order (``frame2.png`` before
``frame10.png``). Decoding is lazy: frames are yielded one by one so a long video never has to fit
in memory.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError

__all__ = ["IMAGE_SUFFIXES", "VideoInfo", "Frame", "probe_video", "iter_frames"]

#: Image files a folder of frames may hold (case-insensitive).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")


@dataclass(frozen=True)
class VideoInfo:
    """What is known about a frame source before decoding it.

    Attributes
    ----------
    path : Path
    kind : str
        ``"video"`` or ``"folder"``.
    fps : float
        Frames per second (the container's, or ``folder_fps`` for a folder).
    n_frames : int
        The container's frame count (an estimate for some codecs; the decoded count is the truth),
        or the number of image files.
    width, height : int
        Size of the first frame, px.
    """

    path: Path
    kind: str
    fps: float
    n_frames: int
    width: int
    height: int


@dataclass(frozen=True)
class Frame:
    """One decoded frame: ``index`` (0-based), ``time`` in s (``index / fps``), ``image`` BGR
    uint8 of shape (H, W, 3)."""

    index: int
    time: float
    image: np.ndarray


def _natural_key(name: str) -> list:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def _folder_images(folder: Path) -> list[Path]:
    files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]
    return sorted(files, key=lambda p: _natural_key(p.name))


def _as_bgr(image: np.ndarray) -> np.ndarray:
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    return image


def _read_image(path: Path) -> np.ndarray | None:
    # imdecode from bytes copes with non-ASCII paths, which cv2.imread does not on every platform
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError:
        return None
    if data.size == 0:
        return None
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None:
        return None
    if img.dtype != np.uint8:  # 16-bit PNG/TIFF: keep the high byte
        img = (img / 257.0).astype(np.uint8) if img.dtype == np.uint16 else img.astype(np.uint8)
    return _as_bgr(img)


def _open_capture(path: Path) -> cv2.VideoCapture:
    cap = cv2.VideoCapture(os.fspath(path))
    if not cap.isOpened():
        cap.release()
        raise InputError(f"{path}: not a video OpenCV can decode")
    return cap


def probe_video(path: str | os.PathLike, folder_fps: float = 25.0) -> VideoInfo:
    """Open a frame source and read its first frame, without decoding the rest.

    Parameters
    ----------
    path : path-like
        A video file or a folder of images.
    folder_fps : float
        The frame rate of a folder of images (it has none of its own).

    Returns
    -------
    VideoInfo

    Raises
    ------
    InputError
        Missing path, not a decodable video, an empty folder, or no decodable first frame.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such video file or folder")
    if p.is_dir():
        if not folder_fps > 0:
            raise InputError(f"{p}: frame rate for a folder of images must be > 0, got {folder_fps}")
        files = _folder_images(p)
        if not files:
            raise InputError(f"{p}: folder holds no image files ({', '.join(IMAGE_SUFFIXES)})")
        first = _read_image(files[0])
        if first is None:
            raise InputError(f"{files[0]}: not a decodable image")
        return VideoInfo(p, "folder", float(folder_fps), len(files), first.shape[1], first.shape[0])
    cap = _open_capture(p)
    try:
        ok, first = cap.read()
        if not ok or first is None:
            raise InputError(f"{p}: video has no decodable frames")
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    finally:
        cap.release()
    if not (np.isfinite(fps) and 0 < fps < 1000):
        raise InputError(f"{p}: video reports no usable frame rate ({fps})")
    first = _as_bgr(first)
    return VideoInfo(p, "video", fps, max(n, 1), first.shape[1], first.shape[0])


def iter_frames(path: str | os.PathLike, folder_fps: float = 25.0,
                max_frames: int | None = None) -> Iterator[Frame]:
    """Decode a video file or a folder of images frame by frame.

    Parameters
    ----------
    path : path-like
        A video file OpenCV decodes (mp4, avi, ...) or a folder of image files.
    folder_fps : float
        Frame rate given to a folder of images.
    max_frames : int, optional
        Stop after this many frames.

    Yields
    ------
    Frame
        ``index``, ``time = index / fps`` in s, and the BGR uint8 image of shape (H, W, 3).
        Every frame has the size of the first (a folder image of another size is an error, as an
        annotated video needs one size).

    Raises
    ------
    InputError
        As :func:`probe_video`; also an undecodable or differently sized image in a folder.
    """
    info = probe_video(path, folder_fps)
    limit = info.n_frames if max_frames is None and info.kind == "folder" else max_frames
    if info.kind == "folder":
        for i, f in enumerate(_folder_images(info.path)):
            if limit is not None and i >= limit:
                return
            img = _read_image(f)
            if img is None:
                raise InputError(f"{f}: not a decodable image")
            if img.shape[:2] != (info.height, info.width):
                raise InputError(f"{f}: frame size {img.shape[1]}x{img.shape[0]} differs from the "
                                 f"first frame's {info.width}x{info.height}")
            yield Frame(i, i / info.fps, img)
        return
    cap = _open_capture(info.path)
    try:
        i = 0
        while limit is None or i < limit:
            ok, img = cap.read()
            if not ok or img is None:
                break
            yield Frame(i, i / info.fps, _as_bgr(img))
            i += 1
    finally:
        cap.release()
