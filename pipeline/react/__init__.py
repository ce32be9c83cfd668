"""``emoreact react``: read a video's faces frame by frame and plan both robots' reactions.

Public API (pure functions and small classes over numpy arrays):

* frames — :func:`iter_frames`, :func:`probe_video` (a video OpenCV decodes, or a folder of images);
* smoothing — :func:`smooth_level` (:func:`kalman_level`, :func:`exponential_level`);
* scheduling — :func:`schedule_reactions` → :class:`ReactionSchedule` of :class:`Gesture`;
* drawing and outputs — :func:`annotate_frame`, :func:`stick_figure`, :class:`VideoSink`,
  :func:`plot_level`, :func:`write_frames_csv`.
"""

from ._draw import PANEL_WIDTH, VideoSink, annotate_frame, arm_points, stick_figure
from ._frames import IMAGE_SUFFIXES, Frame, VideoInfo, iter_frames, probe_video
from ._outputs import plot_level, write_frames_csv
from ._schedule import Gesture, ReactionSchedule, schedule_reactions
from ._smooth import SMOOTHERS, exponential_level, kalman_level, smooth_level

__all__ = [
    "IMAGE_SUFFIXES", "Frame", "VideoInfo", "iter_frames", "probe_video",
    "SMOOTHERS", "exponential_level", "kalman_level", "smooth_level",
    "Gesture", "ReactionSchedule", "schedule_reactions",
    "PANEL_WIDTH", "VideoSink", "annotate_frame", "arm_points", "stick_figure",
    "plot_level", "write_frames_csv",
]
