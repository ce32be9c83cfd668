"""``emoreact react``: read a video's faces frame by frame and plan both robots' reactions.

The stage: :func:`react_video` (a video, the :class:`ReactionModels` loaded once, the
:class:`ReactSettings`) returns a :class:`Reaction` that writes itself (``Reaction.write(folder)``).

Its parts (pure functions and small classes over numpy arrays):

* frames — :func:`iter_frames`, :func:`probe_video` (a video OpenCV decodes, or a folder of images),
  :func:`check_playable` (at least :data:`MIN_FRAMES`), :class:`DecodeReport` (a cut file's
  ``truncated``);
* smoothing — :func:`smooth_level` (:func:`kalman_level`, :func:`exponential_level`);
* scheduling — :func:`schedule_reactions` → :class:`ReactionSchedule` of :class:`Gesture`;
* the chain — :func:`perceive` (Haar + AAM tracking + features + network per frame, and the
  out-of-range gate :func:`novelty_score` / :func:`trusted_frames` and the occlusion gate
  :func:`fit_outliers`),
  :func:`gesture_law` and :func:`plan_hoap3` (the verified HOAP-3 joint plan),
  :func:`imitate_face` (the XIN-REN servo series);
* the optional readings — with a classifier, :class:`ExpressionCrops` (the loop's ``on_face``
  hook: aligned crops classified in batches) -> :class:`Expression`; with a policy,
  :func:`base_plan` (the mobile base, :func:`emoreact.pipeline.policy.plan_base`); with
  ``--gestures``, :class:`BodyPose` (the loop's ``on_image`` hook: the person's BlazePose pose on
  every frame) -> :class:`BodyIntent` (the pose and the LSTM's gesture intent per frame);
* several faces — ``faces = "all"``: :func:`perceive_faces` (:class:`FaceTracks`, a stable id
  per face, :func:`appearance`) → :class:`FaceSet`, the person by :func:`choose_person`;
* many videos — :func:`react_batch` (here, in local worker processes or on a Dask cluster) →
  :class:`BatchResult` of :class:`VideoRow`, which writes ``react/summary.csv`` and ``.h5``;
* drawing and outputs — :func:`annotate_frame`, :func:`stick_figure`, :class:`VideoSink`,
  :func:`plot_level`, :func:`write_frames_csv`.
"""

from ._batch import (BAG_FOLDER, VIDEO_SUFFIXES, BatchResult, VideoRow, batch_folders,
                     expand_videos, react_batch)
from ._faces import FaceSet, FaceTracks, appearance, choose_person, perceive_faces
from ._draw import PANEL_WIDTH, VideoSink, annotate_frame, arm_points, stick_figure
from ._expression import CLASSIFY_BATCH, Expression, ExpressionCrops, base_plan
from ._gestures import POSE_SOURCES, BodyIntent, BodyPose
from ._frames import (IMAGE_SUFFIXES, MIN_FRAMES, DecodeReport, Frame, VideoInfo, check_playable,
                      iter_frames, probe_video)
from ._models import ModelFiles, ReactionModels
from ._reaction import Reaction, check_gestures, react_video, reaction_folder
from ._settings import FACE_MODES, PERSON_RULES, SMOOTHERS, ReactSettings
from ._outputs import plot_level, write_frames_csv
from ._record import frame_columns, reaction_arrays
from ._run import (HoapPlan, Perception, fit_outliers, gesture_law, landmark_boxes, novelty_score,
                   perceive, plan_hoap3, trusted_frames)
from ._schedule import Gesture, ReactionSchedule, schedule_reactions
from ._track import AbsentScan, GuardedTracker
from ._smooth import exponential_level, kalman_level, smooth_level
from ._xinren import XinrenPlan, imitate_face, neutral_face

__all__ = [
    "ModelFiles", "Reaction", "ReactionModels", "ReactSettings", "react_video", "reaction_folder",
    "BAG_FOLDER", "BatchResult", "VideoRow", "VIDEO_SUFFIXES", "batch_folders", "expand_videos",
    "react_batch", "FACE_MODES", "PERSON_RULES", "FaceSet", "FaceTracks", "appearance",
    "choose_person", "perceive_faces",
    "IMAGE_SUFFIXES", "MIN_FRAMES", "DecodeReport", "Frame", "VideoInfo", "check_playable",
    "iter_frames", "probe_video",
    "CLASSIFY_BATCH", "Expression", "ExpressionCrops", "base_plan",
    "POSE_SOURCES", "BodyIntent", "BodyPose", "check_gestures",
    "SMOOTHERS", "exponential_level", "kalman_level", "smooth_level",
    "Gesture", "ReactionSchedule", "schedule_reactions",
    "PANEL_WIDTH", "VideoSink", "annotate_frame", "arm_points", "stick_figure",
    "plot_level", "write_frames_csv",
    "AbsentScan", "GuardedTracker", "Perception", "perceive", "landmark_boxes", "novelty_score", "trusted_frames", "fit_outliers", "HoapPlan", "gesture_law", "plan_hoap3",
    "XinrenPlan", "imitate_face", "neutral_face", "reaction_arrays", "frame_columns",
]
