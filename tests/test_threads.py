"""Same seed, same bits, whatever the environment's BLAS/OpenMP thread counts (issue 12).

``xinren fit-fk``, ``fit-aam`` and ``train`` (DE and backprop) run through the CLI in
subprocesses with ``OPENBLAS_NUM_THREADS = OMP_NUM_THREADS = MKL_NUM_THREADS`` 1 and 2, on the
same tiny inputs, and every array and attribute of their artefacts must be identical — apart from
the fields named volatile in one place (:data:`emoreact.pipeline.artefacts.VOLATILE_ATTRS` /
``VOLATILE_ARRAYS``, through :func:`~emoreact.pipeline.artefacts.artefact_differences`). Each
thread count is one process running the commands one after the other (the thread counts are read
when the BLAS libraries load, once per process). Without :mod:`emoreact.pipeline.threads` the
AAM's texture modes and the BP comparator's weights differ between the two (on a one-core machine
OpenBLAS caps both runs at one thread and the comparison cannot fail).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from emoreact.pipeline.artefacts import artefact_differences
from emoreact.pipeline.threads import STAGE_THREADS, stage_threads

_CONFIG = """
[prepare]
subjects = 10
images_per_subject = 6
image_size = 96
contact_sheet = 0

[fit_aam]
scales = [1.0]
candidates = ["poic", "sdm"]
select_faces = 4
box_max_faces = 16
overlay_faces = 2
sdm_perturbations = 2
sdm_stages = 1

[train]
de_population = 12
de_generations = 40
de_patience = 0
bp_epochs = 20
bp_patience = 0

[xinren]
samples = 2300
partitions = 2
n_train = 2000
n_test = 100
bp_max_iter = 40
"""

# one process per thread count: the commands in order, through the CLI's own entry point
_DRIVER = """
import json, sys
from emoreact.cli.main import cli
for args in json.loads(sys.argv[1]):
    code = cli.main(args=args, prog_name="emoreact", standalone_mode=False)
    if code:
        sys.exit(f"emoreact {' '.join(args)}: exit {code}")
"""

_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _emoreact(commands: list[list[str]], threads: int, config: Path) -> None:
    env = {**os.environ, **{v: str(threads) for v in _THREAD_VARS}}
    args = [["--quiet", "--config", str(config), *c] for c in commands]
    r = subprocess.run([sys.executable, "-c", _DRIVER, json.dumps(args)], env=env,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """``{threads: output folder}`` for 1 and 2 threads, made from the same inputs."""
    root = tmp_path_factory.mktemp("threads")
    config = root / "tiny.toml"
    config.write_text(_CONFIG)
    inputs = root / "inputs"
    _emoreact([["--out", str(inputs), "prepare"], ["--out", str(inputs), "xinren", "collect"]],
              1, config)
    out = {}
    for threads in (1, 2):
        o = out[threads] = root / f"threads{threads}"
        # train reads the one-thread features, so it is compared on identical input
        feats = out[1] / "features.h5"
        _emoreact([
            ["--out", str(o), "fit-aam", "--data", str(inputs / "dataset.h5"),
             "--features", str(o / "features.h5")],
            ["--out", str(o), "xinren", "fit-fk", "--samples-file",
             str(inputs / "xinren_samples.h5")],
            ["--out", str(o), "train", "--features", str(feats)],
            ["--out", str(o), "train", "--method", "backprop", "--features", str(feats)],
        ], threads, config)
    return out


@pytest.mark.parametrize("artefact", ["aam.h5", "features.h5", "xinren_fk.h5", "model.h5",
                                      "model_backprop.h5"])
def test_one_and_two_blas_threads_give_the_same_artefacts(runs, artefact):
    assert artefact_differences(runs[1] / artefact, runs[2] / artefact) == []


def _threads() -> set[int]:
    return {p["num_threads"] for p in threadpool_info()}


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="OpenBLAS caps its threads at the cores")
def test_stage_threads_limits_every_pool_while_any_stage_runs():
    with threadpool_limits(limits=2):
        assert _threads() == {2}

        @stage_threads()
        def stage() -> set[int]:
            with stage_threads():  # nested: still limited, and the outer block keeps its limit
                inner = _threads()
            return inner | _threads()

        assert stage() == {STAGE_THREADS}
        assert _threads() == {2}  # restored after the outermost block
        # two stages in two threads of one process: the one that set the limit leaves first,
        # the other still runs single-threaded
        inside, release, seen = threading.Event(), threading.Event(), []

        def second():
            with stage_threads():
                inside.set()
                release.wait()
                seen.append(_threads())

        with stage_threads():
            worker = threading.Thread(target=second)
            worker.start()
            inside.wait()
        release.set()
        worker.join()
        assert seen == [{STAGE_THREADS}]
