"""The emotion-level network of seed 000 (§3, §6 A): a feed-forward net from AAM features to a
continuous level 1 (very sad) .. 3 (neutral) .. 5 (very happy), trained by Differential Evolution
("neural evolution", Equ. 15), by backpropagation, or by DE followed by gradient steps (hybrid).

The stage (``emoreact train``)::

    settings = TrainSettings(method="de")                       # [train] of configs/default.toml
    trained = train_emotion(features=load_features("outputs/features.h5"), settings=settings,
                            rng=stream(seed, "train"))
    trained.write("outputs/model.h5", seed=seed)                # ARTEFACTS["model"]

and its sweeps (``emoreact train --sweep table1|table2|compare``): :func:`run_sweep` ->
:class:`SweepResult`, whose :meth:`~SweepResult.write` makes ``<out>/train_sweep/``.
"""

from ._backprop import BPResult, BPSettings, glorot_init, run_backprop
from ._data import (
    BASELINES,
    NEUTRAL_ESTIMATORS,
    FeatureSplits,
    Standardiser,
    evaluate,
    feature_baseline,
    feature_mode,
    level_class,
    load_features,
    person_baseline,
    round_level,
    splits_from_arrays,
    subject_baselines,
)
from ._de import (
    DEResult,
    DESettings,
    binomial_crossover,
    initial_population,
    run_de,
    select_donors,
)
from ._model import (
    EmotionModel,
    TrainedModel,
    baseline_relative,
    load_emotion_model,
    model_file,
    model_is_current,
    save_emotion_model,
    train_emotion,
)
from ._network import (
    ACTIVATIONS,
    Architecture,
    PassBuffers,
    augment_T,
    forward,
    loss_and_grad,
    population_forward,
    population_loss,
)
from ._settings import METHODS, TrainSettings
from ._sweep import SWEEP_FOLDER, SWEEPS, SweepResult, run_sweep, sweep_is_current
from ._synthetic import teacher_features

__all__ = [
    "baseline_relative",
    "ACTIVATIONS",
    "Architecture",
    "BASELINES",
    "NEUTRAL_ESTIMATORS",
    "BPResult",
    "BPSettings",
    "DEResult",
    "DESettings",
    "EmotionModel",
    "FeatureSplits",
    "METHODS",
    "PassBuffers",
    "SWEEPS",
    "SWEEP_FOLDER",
    "Standardiser",
    "SweepResult",
    "TrainSettings",
    "TrainedModel",
    "augment_T",
    "binomial_crossover",
    "evaluate",
    "feature_baseline",
    "feature_mode",
    "forward",
    "glorot_init",
    "initial_population",
    "level_class",
    "load_emotion_model",
    "load_features",
    "loss_and_grad",
    "model_file",
    "model_is_current",
    "person_baseline",
    "population_forward",
    "population_loss",
    "round_level",
    "run_backprop",
    "run_de",
    "run_sweep",
    "save_emotion_model",
    "select_donors",
    "splits_from_arrays",
    "subject_baselines",
    "sweep_is_current",
    "teacher_features",
    "train_emotion",
]
