"""Shared fixtures. Each stage adds its own below, in its own block."""

import numpy as np
import pytest


# --- faces (issue 2): a small synthetic data set other stages' tests reuse ------------------------
@pytest.fixture(scope="session")
def synthetic_dataset():
    """12 synthetic subjects x 10 images, 128x128 grey, seed 0 (a FaceDataset; do not modify)."""
    from emoreact.pipeline.faces import PrepareSettings, render_dataset

    settings = PrepareSettings(subjects=12, images_per_subject=10, image_size=128, color=False)
    return render_dataset(settings=settings, rng=np.random.default_rng(0))


@pytest.fixture(scope="session")
def synthetic_dataset_h5(synthetic_dataset, tmp_path_factory):
    """The ``synthetic_dataset`` written as an ``emoreact.dataset`` artefact (path to dataset.h5)."""
    from emoreact.pipeline.dataset import write_dataset

    path = tmp_path_factory.mktemp("synthetic") / "dataset.h5"
    return write_dataset(path, synthetic_dataset, config={"prepare": {"subjects": 12}}, seed=0)
