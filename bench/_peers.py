"""Helpers the benchmarks that compare emoreact with menpofit and dlib share (``bench_aam.py``,
``bench_real_faces.py``): paths, the peer venvs under ``bench/.peers/`` (created on first use),
dlib's model from Debian's ``libdlib-data``, menpo's optional ``fast_dsift`` (cyvlfeat built
against Debian's ``libvlfeat-dev``), the peer worker scripts and the NME/CED summary."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PEERS = HERE / ".peers"
RESULTS = HERE / "results"
REAL = HERE.parent.parent / "shared" / "faces" / "images"
DLIB_MODEL = Path("/usr/share/dlib/shape_predictor_68_face_landmarks.dat")
MENPOFIT_PKGS = ["numpy<2", "scipy<1.14", "menpo==0.11.1", "menpofit==0.7.1"]
DLIB_PKGS = ["numpy<2", "dlib-bin"]
THRESHOLDS = [round(x, 3) for x in np.arange(0.01, 0.1001, 0.005)]

MENPOFIT_WORKER = r'''
import sys, time, warnings, json
warnings.filterwarnings("ignore")
import numpy as np
import menpo.io
from menpo.image import Image
from menpo.shape import PointCloud
from menpo.base import LazyList
from menpofit.aam import HolisticAAM, LucasKanadeAAMFitter, WibergInverseCompositional, ProjectOutInverseCompositional
from menpo.feature import no_op
d = np.load(sys.argv[1], allow_pickle=False)
def img(a, pts=None):
    im = Image(a.astype(np.float64)[None] / 255.0)
    if pts is not None:
        im.landmarks["PTS"] = PointCloud(pts[:, ::-1].astype(np.float64))
    return im
t0 = time.perf_counter()
train = [img(a, p) for a, p in zip(d["train_images"], d["train_landmarks"])]
ns = [int(v) for v in d["n_shape"]]; na = [int(v) for v in d["n_appearance"]]
aam = HolisticAAM(train, group="PTS", holistic_features=no_op, diagonal=float(d["diagonal"]),
                  scales=(0.5, 1.0), max_shape_components=max(ns), max_appearance_components=max(na),
                  verbose=False)
build_s = time.perf_counter() - t0
out = {"build_s": build_s}
for name, cls in (("menpofit_wiberg", WibergInverseCompositional), ("menpofit_poic", ProjectOutInverseCompositional)):
    fitter = LucasKanadeAAMFitter(aam, lk_algorithm_cls=cls, n_shape=ns, n_appearance=na)
    for kind in ("haar", "perturbed"):
        inits = d[f"init_{kind}"]; idx = d[f"idx_{kind}"]
        res = np.zeros(inits.shape, np.float64); ms = np.zeros(len(idx))
        for j, (i, s0) in enumerate(zip(idx, inits)):
            im = img(d["test_images"][i])
            t = time.perf_counter()
            r = fitter.fit_from_shape(im, PointCloud(s0[:, ::-1].astype(np.float64)), max_iters=20)
            ms[j] = (time.perf_counter() - t) * 1e3
            res[j] = r.final_shape.points[:, ::-1]
        out[f"{name}/{kind}/landmarks"] = res; out[f"{name}/{kind}/ms"] = ms
np.savez(sys.argv[2], **out)
'''

DLIB_WORKER = r'''
import sys, time
import numpy as np
import dlib
d = np.load(sys.argv[1], allow_pickle=False)
pred = dlib.shape_predictor(sys.argv[3])
out = {}
for kind in ("haar", "perturbed"):
    boxes = d[f"box_{kind}"]; idx = d[f"idx_{kind}"]
    res = np.zeros((len(idx), 68, 2)); ms = np.zeros(len(idx))
    for j, (i, b) in enumerate(zip(idx, boxes)):
        im = np.ascontiguousarray(d["test_images"][i])
        rect = dlib.rectangle(int(round(b[0])), int(round(b[1])), int(round(b[0] + b[2])), int(round(b[1] + b[3])))
        t = time.perf_counter()
        s = pred(im, rect)
        ms[j] = (time.perf_counter() - t) * 1e3
        res[j] = [(p.x, p.y) for p in s.parts()]
    out[f"dlib/{kind}/landmarks"] = res; out[f"dlib/{kind}/ms"] = ms
np.savez(sys.argv[2], **out)
'''


def ensure_venv(name: str, packages: list[str], probe: str) -> tuple[Path | None, str]:
    """Create ``bench/.peers/<name>`` with ``packages`` unless it already imports ``probe``."""
    venv = PEERS / name
    py = venv / "bin" / "python"
    if py.exists() and subprocess.run([str(py), "-c", f"import {probe}"], capture_output=True).returncode == 0:
        return py, "ok"
    PEERS.mkdir(parents=True, exist_ok=True)
    r = subprocess.run([sys.executable, "-m", "venv", str(venv)], capture_output=True, text=True)
    if r.returncode:
        return None, f"cannot create venv {venv}: {r.stderr.strip()[-300:]}"
    r = subprocess.run([str(py), "-m", "pip", "install", "-q", *packages], capture_output=True, text=True)
    if r.returncode:
        return None, f"pip install {' '.join(packages)} failed: {r.stderr.strip()[-400:]}"
    r = subprocess.run([str(py), "-c", f"import {probe}"], capture_output=True, text=True)
    if r.returncode:
        return None, f"installed but 'import {probe}' fails: {r.stderr.strip()[-300:]}"
    return py, "ok"


def apt_install(package: str, needed: Path) -> str:
    """Install Debian's ``package`` unless the file ``needed`` is there: "ok" or why not."""
    if needed.exists():
        return "ok"
    if shutil.which("apt-get") is None:
        return f"{needed} missing and no apt-get to install {package}"
    for cmd in (["apt-get", "update", "-qq"], ["apt-get", "install", "-y", "-qq", package]):
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode:
            return f"{' '.join(cmd)} failed: {r.stderr.strip()[-300:]}"
    return "ok" if needed.exists() else f"{package} installed but {needed} is absent"


def ensure_dlib_model() -> str:
    return apt_install("libdlib-data", DLIB_MODEL)


def summary(pred: np.ndarray, truth: np.ndarray, ms: np.ndarray) -> dict:
    from emoreact.pipeline.aam import nme

    e = np.atleast_1d(nme(pred, truth))
    return {"n": int(e.size), "nme_mean": round(float(e.mean()), 5),
            "nme_median": round(float(np.median(e)), 5),
            "frac_below_0.08": round(float(np.mean(e < 0.08)), 4),
            "ms_median": round(float(np.median(ms)), 3), "ms_mean": round(float(np.mean(ms)), 3),
            "ced": [round(float(np.mean(e <= t)), 4) for t in THRESHOLDS]}




VLFEAT_HEADER = Path("/usr/include/vl/dsift.h")
CYVLFEAT_SDIST = "cyvlfeat==0.7.1"


def ensure_fast_dsift(py: Path) -> str:
    """Make ``from menpo.feature import fast_dsift`` work in the menpofit venv ``py``.

    menpo's dense SIFT comes from cyvlfeat, an optional dependency with no wheel on PyPI; its
    0.7.1 sdist needs the VLFeat C library (Debian's ``libvlfeat-dev``) and misses its own
    ``cyvlfeat/`` include path, which ``CFLAGS`` adds here. Returns "ok" or why not.
    """
    probe = [str(py), "-c", "from menpo.feature import fast_dsift"]
    if subprocess.run(probe, capture_output=True).returncode == 0:
        return "ok"
    why = apt_install("libvlfeat-dev", VLFEAT_HEADER)
    if why != "ok":
        return why
    with tempfile.TemporaryDirectory() as tmp:
        r = subprocess.run([str(py), "-m", "pip", "download", "-q", "--no-deps", "--no-binary", ":all:",
                            "-d", tmp, CYVLFEAT_SDIST], capture_output=True, text=True)
        sdists = sorted(Path(tmp).glob("cyvlfeat-*.tar.gz"))
        if r.returncode or not sdists:
            return f"pip download {CYVLFEAT_SDIST} failed: {r.stderr.strip()[-300:]}"
        shutil.unpack_archive(str(sdists[0]), tmp)
        src = next(p for p in Path(tmp).iterdir() if p.is_dir() and p.name.startswith("cyvlfeat-"))
        env = {**os.environ, "CFLAGS": f"-I{src / 'cyvlfeat'}"}
        r = subprocess.run([str(py), "-m", "pip", "install", "-q", str(src)], capture_output=True,
                           text=True, env=env)
        if r.returncode:
            return f"building {CYVLFEAT_SDIST} failed: {r.stderr.strip()[-400:]}"
    r = subprocess.run(probe, capture_output=True, text=True)
    return "ok" if r.returncode == 0 else f"cyvlfeat installed but fast_dsift fails: {r.stderr.strip()[-300:]}"


def write_worker(name: str, text: str) -> Path:
    """Write a worker script to ``bench/.peers/<name>`` and return its path."""
    PEERS.mkdir(parents=True, exist_ok=True)
    path = PEERS / name
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return path
