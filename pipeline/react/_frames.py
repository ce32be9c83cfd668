"""Frames of a video file or of a folder of images, with their own frame rate.

OpenCV's ``VideoCapture`` decodes the container (mp4, avi, mkv, ... whatever its FFmpeg build
reads); a folder is read as its image files in natural name order (``frame2.png`` before
``frame10.png``). Decoding is lazy: frames are yielded one by one so a long video never has to fit
in memory.

A damaged or cut file is not taken for a short one: :func:`iter_frames` fills a
:class:`DecodeReport` comparing the frames decoded with the container's frame count and duration
(``truncated`` when more than :data:`TRUNCATION_TOLERANCE` of them are missing), which react stores
in ``reaction.h5``, shows in its summary line and warns about. FFmpeg's own log lines (``[mpeg4 @
0x...] ac-tex damaged``) are silenced unless ``OPENCV_FFMPEG_LOGLEVEL`` is set: the report says
what they meant, in one line.
"""

from __future__ import annotations

import math
import os
import queue
import re
import threading
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import EmoreactWarning, InputError

__all__ = ["IMAGE_SUFFIXES", "MIN_FRAMES", "MAX_FPS", "MIN_FPS", "TRUNCATION_TOLERANCE",
           "DecodeReport", "VideoInfo", "Frame", "check_playable", "probe_video", "iter_frames"]

#: Image files a folder of frames may hold (case-insensitive).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")
#: The frame rates a video may declare, Hz: 1e-300 or inf is a damaged header, not a video.
MIN_FPS, MAX_FPS = 0.1, 1000.0
#: Fewest frames react can smooth, schedule and imitate (checked before any work).
MIN_FRAMES = 3
#: Share of the container's frames (at least 2 frames) that may be missing before a video is
#: reported truncated: frame counts of some containers are estimates from the duration.
TRUNCATION_TOLERANCE = 0.01

# FFmpeg's decoder messages go straight to stderr, before emoreact's one line; quiet unless asked
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")


@dataclass
class DecodeReport:
    """What decoding a frame source found, filled by :func:`iter_frames` as it goes.

    Attributes
    ----------
    expected : int
        Frames the container declares (``CAP_PROP_FRAME_COUNT``; files of a folder), or the
        ``max_frames`` limit when that is smaller; 0 when unknown.
    decoded : int
        Frames actually decoded.
    expected_s, decoded_s : float
        The same as durations, s (``frames / fps``).
    truncated : bool
        The source ended before ``expected`` by more than :data:`TRUNCATION_TOLERANCE` (at least
        2 frames): a cut or damaged file.
    finished : bool
        Decoding reached the end of the source (or the limit); False while frames are still
        being read or when the consumer stopped early.
    """

    expected: int = 0
    decoded: int = 0
    expected_s: float = 0.0
    decoded_s: float = 0.0
    truncated: bool = False
    finished: bool = False

    def attrs(self) -> dict[str, object]:
        """The report as ``reaction.h5`` root attributes."""
        return {"frames_expected": int(self.expected), "frames_decoded": int(self.decoded),
                "frames_expected_s": float(self.expected_s),
                "frames_decoded_s": float(self.decoded_s), "truncated": bool(self.truncated)}

    def message(self, path: str | os.PathLike) -> str | None:
        """One warning line when the source was truncated, else None."""
        if not self.truncated:
            return None
        return (f"{path}: truncated: decoded {self.decoded} of the {self.expected} frames "
                f"({self.decoded_s:.1f} of {self.expected_s:.1f} s) the file declares; the "
                "results cover the decoded part only")

    def _finish(self, decoded: int, fps: float, limit: int | None, declared: int) -> None:
        expected = declared if limit is None else min(declared, limit)
        missing = expected - decoded
        self.expected, self.decoded = int(expected), int(decoded)
        self.expected_s, self.decoded_s = expected / fps, decoded / fps
        self.truncated = declared > 0 and missing > max(2.0, TRUNCATION_TOLERANCE * expected)
        self.finished = True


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
        if not (math.isfinite(folder_fps) and MIN_FPS <= folder_fps <= MAX_FPS):
            raise InputError(f"{p}: frame rate for a folder of images must be "
                             f"{MIN_FPS:g}..{MAX_FPS:g}, got {folder_fps}")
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
    if not (np.isfinite(fps) and MIN_FPS <= fps <= MAX_FPS):
        raise InputError(f"{p}: video reports no usable frame rate ({fps:g} fps; "
                         f"{MIN_FPS:g}..{MAX_FPS:g} expected): a damaged header")
    first = _as_bgr(first)
    return VideoInfo(p, "video", fps, max(n, 1), first.shape[1], first.shape[0])


def check_playable(info: VideoInfo, max_frames: int | None = None,
                   min_frames: int = MIN_FRAMES) -> VideoInfo:
    """Refuse, before any work, a source too short to react to.

    Parameters
    ----------
    info : VideoInfo
        :func:`probe_video`.
    max_frames : int, optional
        The frame limit react will read with.
    min_frames : int

    Raises
    ------
    InputError
        The container declares (or the limit leaves) fewer than ``min_frames`` frames.
    """
    n = info.n_frames if not max_frames else min(info.n_frames, int(max_frames))
    if n < min_frames:
        raise InputError(f"{info.path}: {'has' if n == info.n_frames else 'is limited to'} "
                         f"{n} frame(s); react needs at least {min_frames}")
    return info


def iter_frames(path: str | os.PathLike, folder_fps: float = 25.0,
                max_frames: int | None = None,
                report: DecodeReport | None = None, read_ahead: int = 0) -> Iterator[Frame]:
    """Decode a video file or a folder of images frame by frame.

    Parameters
    ----------
    path : path-like
        A video file OpenCV decodes (mp4, avi, ...) or a folder of image files.
    folder_fps : float
        Frame rate given to a folder of images.
    max_frames : int, optional
        Stop after this many frames.
    report : DecodeReport, optional
        Filled when decoding ends: frames decoded against those the container declares. A
        truncated video also gives an :class:`~emoreact.pipeline.errors.EmoreactWarning`.
    read_ahead : int
        Decode up to this many frames ahead in a background thread (0: decode in the caller's
        thread). Same frames, same order, same errors; on a second core the decoding then
        overlaps the caller's work on each frame.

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
        files = _folder_images(info.path)[:limit]
        images: Iterator = (_read_image(f) for f in files)
        if read_ahead > 0:
            images = _ahead(images, read_ahead)
        try:
            for i, (f, img) in enumerate(zip(files, images)):
                if img is None:
                    raise InputError(f"{f}: not a decodable image")
                if img.shape[:2] != (info.height, info.width):
                    raise InputError(f"{f}: frame size {img.shape[1]}x{img.shape[0]} differs "
                                     f"from the first frame's {info.width}x{info.height}")
                yield Frame(i, i / info.fps, img)
        finally:
            images.close()  # a read-ahead thread is joined
        if report is not None:
            report._finish(min(info.n_frames, limit or info.n_frames), info.fps, limit,
                           info.n_frames)
        return
    cap = _open_capture(info.path)
    try:
        declared = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        i = 0
        images = _reads(cap, limit)
        if read_ahead > 0:
            images = _ahead(images, read_ahead)
        try:
            for img in images:
                yield Frame(i, i / info.fps, img)
                i += 1
        finally:
            images.close()  # a read-ahead thread is joined before the capture is released
        report = DecodeReport() if report is None else report
        report._finish(i, info.fps, limit, max(declared, 0))
        if report.truncated:
            warnings.warn(report.message(info.path), EmoreactWarning, stacklevel=2)
    finally:
        cap.release()


_END = object()  # the decoder's last item: the sequence ended (its error, if any, beside it)


def io_depth() -> int:
    """Frames react decodes (and encodes) ahead in background threads: 4 when this process may
    run on more than one core, else 0 (on one core a thread only adds switches)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        cores = os.cpu_count() or 1
    return 4 if cores > 1 else 0


def _ahead(items: Iterator, depth: int) -> Iterator:
    """Yield ``items`` in order while a background thread computes the next ``depth``.

    OpenCV decodes with the GIL released, so on a machine with a second core the decoding of
    frame i + 1 overlaps the caller's work on frame i. An exception raised by ``items`` is
    raised here, where it happened in the sequence. Closing this iterator early (``break``, an
    error in the caller) stops and joins the thread before returning, so the caller may then
    release what ``items`` reads from. ``items`` must not warn (warnings are not thread-local
    before Python 3.14): the callers give theirs in their own thread.
    """
    q: queue.Queue = queue.Queue(maxsize=max(1, int(depth)))
    stop = threading.Event()
    error: list[BaseException] = []

    def put(item) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for item in items:
                if not put(item):
                    return
        except BaseException as exc:  # handed to the consumer, raised there
            error.append(exc)
        put(_END)

    worker = threading.Thread(target=produce, name="emoreact-decode", daemon=True)
    worker.start()
    try:
        while True:
            item = q.get()
            if item is _END:
                if error:
                    raise error[0]
                return
            yield item
    finally:
        stop.set()
        worker.join()


def _reads(cap: cv2.VideoCapture, limit: int | None) -> Iterator[np.ndarray]:
    i = 0
    while limit is None or i < limit:
        ok, img = cap.read()
        if not ok or img is None:
            return
        yield _as_bgr(img)
        i += 1
