"""The emotion-level network of seed 000 (§3, §6 A): a feed-forward net from AAM features to a
continuous level 1 (very sad) .. 3 (neutral) .. 5 (very happy), trained by Differential Evolution
("neural evolution", Equ. 15), by backpropagation, or by DE followed by gradient steps (hybrid).
"""

from ._backprop import BPResult, BPSettings, glorot_init, run_backprop
from ._data import (
    BASELINES,
    FEATURES_SCHEMA,
    FeatureSplits,
    Standardiser,
    evaluate,
    feature_baseline,
    level_class,
    load_features,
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
    METHODS,
    MODEL_SCHEMA,
    EmotionModel,
    TrainSettings,
    load_emotion_model,
    save_emotion_model,
    settings_from_config,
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
from ._synthetic import teacher_features

__all__ = [
    "ACTIVATIONS",
    "Architecture",
    "BASELINES",
    "PassBuffers",
    "BPResult",
    "BPSettings",
    "DEResult",
    "DESettings",
    "EmotionModel",
    "FEATURES_SCHEMA",
    "FeatureSplits",
    "METHODS",
    "MODEL_SCHEMA",
    "Standardiser",
    "TrainSettings",
    "augment_T",
    "binomial_crossover",
    "evaluate",
    "feature_baseline",
    "forward",
    "glorot_init",
    "initial_population",
    "level_class",
    "load_emotion_model",
    "load_features",
    "loss_and_grad",
    "population_forward",
    "population_loss",
    "round_level",
    "run_backprop",
    "run_de",
    "save_emotion_model",
    "select_donors",
    "settings_from_config",
    "splits_from_arrays",
    "subject_baselines",
    "teacher_features",
    "train_emotion",
]
