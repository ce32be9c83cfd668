"""Issue 10: no input, option or fault may overwrite the wrong file, hang the machine or pass
silently. Each reported case through the CLI: exit code, one stderr line without a traceback,
and every pre-existing file byte-identical afterwards; resource faults (Ctrl-C, ``ulimit -f``)
in real subprocesses; a seeded fuzz of every artefact kind the small run makes."""

import errno
import hashlib
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from emoreact.cli.main import cli
from emoreact.pipeline import artefacts, settings as settings_module
from emoreact.pipeline.artefacts import check_values, read_artefact, read_header, write_artefact
from emoreact.pipeline.errors import ArtefactError, ConfigError, EmoreactError, ResourceError

EMOREACT = Path(sys.executable).with_name("emoreact")
ENV = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
PREPARE = ("prepare", "--subjects", "4", "--per-subject", "6", "--size", "64")


def _run(out, *args):
    return CliRunner().invoke(cli, ["--quiet", "--out", str(out), *map(str, args)])


def _hashes(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _one_line(text: str) -> str:
    lines = text.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in text, text
    return lines[0]


def _refused(out: Path, *args, match: str = "") -> str:
    """Run, expect exit 1 with one stderr line, and nothing in ``out`` changed."""
    before = _hashes(out) if out.is_dir() else {}
    res = _run(out, *args)
    assert res.exit_code == 1, (res.exit_code, res.output, res.stderr)
    line = _one_line(res.stderr)
    assert line.startswith("emoreact: error: ") and "internal error" not in line, line
    assert match in line, line
    assert (_hashes(out) if out.is_dir() else {}) == before
    return line


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A small finished run: dataset.h5 (24 faces), aam.h5, features.h5, model.h5."""
    out = tmp_path_factory.mktemp("run")
    for args in (PREPARE, ("fit-aam",), ("train", "--generations", "3", "--population", "6")):
        res = _run(out, *args)
        if res.exit_code != 0:
            pytest.fail(f"stage {args[0]} failed: {res.stderr.strip()[:300]}")
    return out


@pytest.fixture
def out(run, tmp_path):
    """A private copy of the run to damage."""
    dst = tmp_path / "o"
    shutil.copytree(run, dst)
    return dst


# ------------------------------------------------ 1. an output path naming another artefact


def test_an_output_never_replaces_an_input_or_another_kind(out, tmp_path):
    _refused(out, "fit-aam", "--model", out / "aam.h5", "--features", out / "dataset.h5",
             match="over its own input")
    _refused(out, "train", "--output", out / "aam.h5", match="Active Appearance Model")
    _refused(out, "train", "--output", out / "features.h5", match="own input")
    (out / "notes.txt").write_text("mine")
    _refused(out, "train", "--output", out / "notes.txt", match="not an HDF5 artefact")
    os.symlink(out / "dataset.h5", out / "link.h5")  # the same file under another name
    _refused(out, "fit-aam", "--features", out / "link.h5", match="own input")
    # the one check sits in write_artefact too, for library callers
    with pytest.raises(ArtefactError, match="refusing to replace"):
        write_artefact(out / "model.h5", artefacts.ARTEFACTS["aam"], {"x": np.zeros(2)})
    with pytest.raises(ArtefactError, match="own input"):
        write_artefact(out / "dataset.h5", artefacts.ARTEFACTS["dataset"], {"x": np.zeros(2)},
                       inputs=[out / "dataset.h5"])
    # the same kind is replaced (a rerun), an empty file too
    (tmp_path / "empty.h5").write_bytes(b"")
    write_artefact(tmp_path / "empty.h5", "emoreact.test", {"x": np.zeros(2)})
    write_artefact(tmp_path / "empty.h5", "emoreact.test", {"x": np.ones(2)})
    assert read_artefact(tmp_path / "empty.h5", "emoreact.test")["x"][0] == 1.0


def test_an_unwritable_out_fails_before_the_work(tmp_path):
    (tmp_path / "file").write_text("a file, not a folder")
    _refused(tmp_path / "file" / "o", *PREPARE, match="not a folder")


# ------------------------------------------------------ 2. non-finite values in artefacts


@pytest.mark.parametrize("damage,match", [
    (lambda f: f["layers/0"].__setitem__((0, 0), np.inf), "'layers/0' holds NaN or inf"),
    (lambda f: f["layers/0"].__setitem__((0, 1), np.nan), "'layers/0' holds NaN or inf"),
    (lambda f: f["x_mean"].__setitem__(2, np.nan), "'x_mean'"),
    (lambda f: f["x_std"].__setitem__(1, 0.0), "'x_std' holds NaN or inf or values <= 0"),
])
def test_a_model_with_non_finite_values_is_refused_when_read(out, damage, match):
    with h5py.File(out / "model.h5", "r+") as f:
        damage(f)
    clip = out / "clip.avi"
    _write_video(clip, 4)
    line = _refused(out, "react", clip, match=match)
    assert "model.h5" in line and not (out / "react").exists()


def test_every_loader_checks_its_numbers(out):
    from emoreact.pipeline.aam import load_aam
    from emoreact.pipeline.dataset import read_dataset

    with h5py.File(out / "aam.h5", "r+") as f:
        f["mean_shape"][0, 0] = np.inf
    with pytest.raises(ArtefactError, match="aam.h5: dataset 'mean_shape'"):
        load_aam(out / "aam.h5")
    with h5py.File(out / "dataset.h5", "r+") as f:
        del f["split"]
        f["split"] = np.full(24, np.nan)  # a NaN split
    with pytest.raises(ArtefactError, match="'split' holds NaN"):
        read_dataset(out / "dataset.h5")
    _refused(out, "fit-aam", "--force", match="'split' holds NaN")
    art = read_artefact(out / "model.h5", None, None)
    assert check_values(art, allow_nan=("curve/*", "test/*"), positive=("x_std",)) is art


# -------------------------------------------------------- 3. Ctrl-C during an HDF5 write

_SLOW_WRITER = """
import sys, time
import emoreact.pipeline.artefacts as a
marker, argv = sys.argv[1], sys.argv[2:]
plain = a._dataset_options
def slow(arr, compress):  # the write of each dataset takes 0.15 s: a window to hit
    open(marker, "a").close()
    time.sleep(0.15)
    return plain(arr, compress)
a._dataset_options = slow
from emoreact.cli.main import main
main(argv)
"""


# the console script's own two lines, with every first import of numpy (which the entry point
# must not need before it can catch Ctrl-C) held 2 s: a window to hit during start-up imports
_SLOW_IMPORT = """
import sys, time
marker, argv = sys.argv[1], sys.argv[2:]
class HoldNumpy:
    def find_spec(self, name, path=None, target=None):
        if name == "numpy":
            sys.meta_path.remove(self)
            open(marker, "a").close()
            time.sleep(2.0)
        return None
sys.meta_path.insert(0, HoldNumpy())
from emoreact.cli.main import main
main(argv)
"""


# an atexit callback (the interpreter's teardown, after main() has its exit code) held 1 s
_SLOW_EXIT = """
import atexit, sys, time
marker, argv = sys.argv[1], sys.argv[2:]
def teardown():
    open(marker, "a").close()
    time.sleep(1.0)
atexit.register(teardown)
from emoreact.cli.main import main
main(argv)
"""


def _datasets(group):
    """Every dataset below an HDF5 group."""
    import h5py

    for item in group.values():
        if isinstance(item, h5py.Dataset):
            yield item
        else:
            yield from _datasets(item)


_DEFAULT_SIGINT = ("import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
                   "os.execv(sys.argv[1], sys.argv[1:])")


def _interrupt(argv, delay, marker=None, script=_SLOW_WRITER):
    """Start a CLI subprocess, SIGINT it ``delay`` s after ``marker`` appears (or after start);
    with a marker the CLI runs under ``script``, which makes it."""
    cmd = [sys.executable, "-c", script, str(marker), *argv] if marker else \
        [str(EMOREACT), *argv]
    # the child starts with Ctrl-C's default disposition, as from a terminal: an ignored SIGINT
    # is inherited across exec, and something earlier in a full pytest session leaves it ignored
    # in this process (a child of an ignoring parent then rightly ignores Ctrl-C: exit 0). A
    # small exec wrapper restores it, not preexec_fn: Python code run between fork and exec in
    # this multithreaded process (JAX's threads, by then) could deadlock
    p = subprocess.Popen([sys.executable, "-c", _DEFAULT_SIGINT, *cmd], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env=ENV)
    t0 = time.monotonic()
    while marker is not None and not marker.exists() and p.poll() is None \
            and time.monotonic() - t0 < 60:
        time.sleep(0.002)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    return p.returncode, err.decode()


def test_ctrl_c_during_a_write_leaves_the_previous_artefact_and_exits_130(run, tmp_path):
    old = (run / "dataset.h5").read_bytes()
    argv = lambda o: ["--quiet", "--out", str(o), "--seed", "7", *PREPARE]  # noqa: E731
    # at the start of the write, amid it, within its last dataset (each dataset's write is held
    # 0.15 s by the hook, so the write lasts 0.15 s x datasets): each a real SIGINT to a real
    # process. Every attempt must keep the invariant (the old file, or the whole new one, and no
    # .partial); each moment must give exit 130 with one line in one of three attempts
    import h5py

    with h5py.File(run / "dataset.h5", "r") as f:
        n = sum(1 for _ in _datasets(f))
    for d in (0.0, 0.15 * n / 2, 0.15 * (n - 1) + 0.05):
        seen = []
        for attempt in range(3):
            o = tmp_path / f"o{d:.2f}_{attempt}"
            o.mkdir()
            shutil.copy(run / "dataset.h5", o / "dataset.h5")
            code, err = _interrupt(argv(o), d, o / "writing")
            assert not list(o.glob("*.partial")), (d, err)
            now = (o / "dataset.h5").read_bytes()
            assert now == old or read_header(o / "dataset.h5")["seed"] == 7, (d, err)
            seen.append(code)
            if code == 130:
                assert _one_line(err) == "emoreact: interrupted"
                assert now == old
                break
        assert 130 in seen, (d, seen)
    # no hook: a SIGINT at an arbitrary moment of an ordinary run holds the same invariant
    o = tmp_path / "plain"
    o.mkdir()
    shutil.copy(run / "dataset.h5", o / "dataset.h5")
    code, err = _interrupt(argv(o), 2.5)
    assert code in (0, 130), err
    if code == 130:
        assert _one_line(err) == "emoreact: interrupted"
    new = (o / "dataset.h5").read_bytes()
    assert new == old or read_header(o / "dataset.h5")["seed"] == 7
    assert not list(o.glob("*.partial"))


def test_ctrl_c_during_start_up_imports_is_one_line_and_exit_130(run, tmp_path):
    # numpy (and so h5py, OpenCV, the stages) is first imported after main() has taken over
    # Ctrl-C: an interrupt while the command is still loading is the same one line and exit 130,
    # not a traceback and death by SIGINT (-2); the artefact there is untouched
    old = (run / "dataset.h5").read_bytes()
    o = tmp_path / "o"
    o.mkdir()
    shutil.copy(run / "dataset.h5", o / "dataset.h5")
    code, err = _interrupt(["--quiet", "--out", str(o), *PREPARE], 0.3, o / "importing",
                           script=_SLOW_IMPORT)
    assert (o / "importing").exists(), err
    assert code == 130, err
    assert _one_line(err) == "emoreact: interrupted"
    assert (o / "dataset.h5").read_bytes() == old
    # and the entry point's own module needs none of it
    probe = "import sys, emoreact.cli.main; print(sorted({'numpy', 'h5py', 'cv2'} & set(sys.modules)))"
    assert subprocess.run([sys.executable, "-c", probe], env=ENV, capture_output=True,
                          text=True, check=True).stdout.strip() == "[]"


def test_ctrl_c_after_the_run_is_over_keeps_its_exit_code(tmp_path):
    # once main() knows the exit code Ctrl-C is ignored: an interrupt in the interpreter's
    # teardown neither prints a traceback nor ends the process by the signal (exit -2: Python
    # puts its handlers back to the default late in finalisation)
    marker = tmp_path / "exiting"
    code, err = _interrupt(["--version"], 0.3, marker, script=_SLOW_EXIT)
    assert marker.exists(), err
    assert (code, err) == (0, "")


# ------------------------------------------------------ 4. a full disk, a file-size limit


def test_a_file_size_limit_is_one_line_and_damages_nothing(out):
    before = _hashes(out)
    for args in ([*PREPARE, "--force", "--subjects", "8"], ["fit-aam", "--force"]):
        res = subprocess.run(["bash", "-c", 'ulimit -f 64; exec "$0" "$@"', str(EMOREACT),
                              "--quiet", "--out", str(out), *args],
                             capture_output=True, text=True, env=ENV, timeout=120)
        assert res.returncode == 1, (res.returncode, res.stderr)
        line = _one_line(res.stderr)
        assert "cannot write it: file too large for the file-size limit" in line, line
        assert _hashes(out) == before and not list(out.glob("*.partial"))


def test_a_full_disk_is_a_resource_error_and_the_old_file_stays(tmp_path, monkeypatch):
    path = write_artefact(tmp_path / "a.h5", "emoreact.test", {"x": np.zeros(3)})
    old = path.read_bytes()

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(artefacts.os, "fsync", full)
    with pytest.raises(ResourceError, match=r"a.h5: cannot write it: no space left"):
        write_artefact(path, "emoreact.test", {"x": np.ones(1000)})
    assert path.read_bytes() == old and not (tmp_path / "a.h5.partial").exists()


# ------------------------------------------------- 5. sizes: upper bounds, memory estimates


@pytest.mark.parametrize("args,match", [
    (("prepare", "--subjects", 10**9), "[prepare] subjects must be at most 100,000"),
    (("prepare", "--per-subject", 10**6), "images_per_subject must be at most"),
    (("prepare", "--subjects", 100_000, "--per-subject", 1000), "at most 10,000,000 faces"),
    (("prepare", "--size", 100_000), "image_size must be at most 4,096"),
    (("trajectory", "build", "--level-step", 1e-6), "level_step"),
    (("xinren", "collect", "--samples", 10**9), "samples must be at most"),
    (("train", "--units", 10**9), "units must be at most 4,096"),
    (("train", "--population", 10**9), "de_population must be at most"),
])
def test_every_size_has_an_upper_bound_checked_before_any_work(tmp_path, args, match):
    _refused(tmp_path / "o", *args, match=match)
    assert not (tmp_path / "o").exists()


def test_big_stages_estimate_their_memory_and_refuse_up_front(out, monkeypatch):
    monkeypatch.setattr(settings_module, "available_memory", lambda: 4096)  # a 4 KiB machine
    for args, what in ((PREPARE + ("--force",), "prepare: 24 faces of 64x64"),
                       (("fit-aam", "--force"), "fit-aam on 24 faces of 64x64"),
                       (("train", "--force"), "train de")):
        line = _refused(out, *args, match=what)
        assert "of memory, more than the 4 KiB available" in line


def test_a_declared_huge_dataset_is_refused_not_allocated(tmp_path):
    path = write_artefact(tmp_path / "f.h5", "emoreact.test", {"x": np.zeros(2)})
    with h5py.File(path, "r+") as f:  # 8 TB declared, nothing stored
        f.create_dataset("huge", shape=(2**40,), dtype="f8", chunks=(1024,))
    with pytest.raises(ResourceError, match="'huge' of shape"):
        read_artefact(path, "emoreact.test")
    assert read_artefact(path, "emoreact.test", names=["x"])["x"].shape == (2,)


def test_limits_are_documented_in_each_class_and_the_readme():
    from emoreact.pipeline.settings import SETTINGS
    import emoreact.pipeline.aam, emoreact.pipeline.emotion, emoreact.pipeline.faces  # noqa
    import emoreact.pipeline.hoap3, emoreact.pipeline.policy, emoreact.pipeline.react  # noqa
    import emoreact.pipeline.xinren  # noqa: F401

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")
    limits = readme[readme.index("### Limits"):]
    for section, cls in SETTINGS.items():
        for key, bound in cls.LIMITS.items():
            assert f"{key} <= {bound:,}" in (cls.__doc__ or ""), (section, key)
            assert f"`{key}` | {bound:,}" in limits, (section, key)
            with pytest.raises(ConfigError, match=key):  # its limit, or a rule the value breaks
                cls(**{key: bound + 1}) if not isinstance(getattr(cls(), key), tuple) else \
                    cls(**{key: (bound + 1,) * len(getattr(cls(), key))})


# ------------------------------------------------------------------ 6. a truncated video


def _write_video(path: Path, n: int, size=(64, 48), fps=25.0) -> None:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    for i in range(n):
        w.write(np.full((size[1], size[0], 3), (i * 10) % 255, np.uint8))
    w.release()


def test_a_truncated_video_is_said_stored_and_shown(out):
    full = out / "full.avi"  # a synthetic person, 60 frames; AVI: its header survives a cut
    assert _run(out, "prepare", "video", full, "--schedule", "0:3, 2.4:4", "--width", 160,
                "--height", 120).exit_code == 0
    data = full.read_bytes()
    (out / "cut.avi").write_bytes(data[: int(len(data) * 0.4)])
    cfg = out / "quick.toml"
    cfg.write_text("[react]\nannotate = false\n")
    res = subprocess.run([str(EMOREACT), "--config", str(cfg), "--out", str(out), "react",
                          str(out / "cut.avi")], capture_output=True, text=True, env=ENV,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    line = _one_line(res.stderr)  # and no FFmpeg decoder lines before it
    assert "cut.avi: truncated: decoded" in line and "of the 61 frames" in line, line
    assert "TRUNCATED:" in res.stdout and "of 61 frames decoded" in res.stdout
    attrs = read_header(out / "react" / "cut" / "reaction.h5")["attrs"]
    assert attrs["truncated"] is True or attrs["truncated"] == 1
    assert attrs["frames_expected"] == 61 and 0 < attrs["frames_decoded"] < 30


def test_impossible_frame_rates_and_too_short_videos_fail_before_the_work(out):
    _write_video(out / "two.avi", 2)
    _refused(out, "react", out / "two.avi", match="has 2 frame(s); react needs at least 3")
    _write_video(out / "slow.avi", 6)
    d = bytearray((out / "slow.avi").read_bytes())
    at = d.index(b"strh") + 28  # AVI stream header: dwScale, dwRate -> fps = rate / scale
    d[at:at + 8] = struct.pack("<II", 0xFFFFFFFF, 1)
    (out / "slow.avi").write_bytes(bytes(d))
    _refused(out, "react", out / "slow.avi", match="no usable frame rate")
    frames = out / "frames"
    frames.mkdir()
    for i in range(3):
        cv2.imwrite(str(frames / f"{i}.png"), np.zeros((20, 20), np.uint8))
    _refused(out, "react", frames, "--fps", "1e-300", match="folder_fps")


# ------------------------------------------------------------- 7. impossible landmarks


def _pts_folder(folder: Path, points: np.ndarray, name="face") -> Path:
    folder.mkdir(exist_ok=True)
    cv2.imwrite(str(folder / f"{name}.png"), np.full((100, 120), 128, np.uint8))
    body = "\n".join(f"{x} {y}" for x, y in points)
    (folder / f"{name}.pts").write_text(f"version: 1\nn_points: {len(points)}\n{{\n{body}\n}}\n")
    return folder


def test_landmarks_outside_the_image_name_the_file_and_point(tmp_path):
    rng = np.random.default_rng(0)
    pts = 30 + rng.uniform(0, 40, (68, 2))
    far = pts.copy()
    far[5] = (1e30, 40)
    line = _refused(tmp_path / "o", "prepare", "--source", "pts", _pts_folder(tmp_path / "a", far),
                    match="face.pts: point 6 at (1e+30, 40")
    assert "outside the 120x100 image" in line
    _refused(tmp_path / "o", "prepare", "--source", "pts",
             _pts_folder(tmp_path / "b", pts * 1e6), match="outside the 120x100 image")
    flat = pts.copy()
    flat[:, 1] = 50.0  # a box 0 px high
    _refused(tmp_path / "o", "prepare", "--source", "pts", _pts_folder(tmp_path / "c", flat),
             match="landmarks span only")


def test_an_asf_image_name_leaving_its_folder_is_an_input_error(tmp_path):
    imm = tmp_path / "imm"
    imm.mkdir()
    rows = "\n".join(f"0 0 {0.3 + 0.01 * i} {0.4 + 0.005 * i} 0 {i} {i}" for i in range(58))
    (imm / "01-1m.asf").write_text(f"58\n{rows}\n../..\n")
    _refused(tmp_path / "o", "prepare", "--source", "imm", imm,
             match="must be a file name beside the .asf file")


# ---------------------------------------------------- 8. options validated before any work


def test_a_seed_beyond_64_bits_fails_at_once(tmp_path):
    _refused(tmp_path / "o", "--seed", 2**70, *PREPARE, match="0..2**63-1")
    assert not (tmp_path / "o").exists()
    assert _run(tmp_path / "o", "--seed", 2**63 - 1, "prepare", "--help").exit_code == 0


@pytest.mark.parametrize("toml,args,match", [
    ("[prepare]\nsubjects = 12.5\n", ("prepare",), "subjects) must be a whole number"),
    ("[prepare]\nsubjects = 12.0\n", ("prepare",), "subjects) must be a whole number"),
    ("[fit_aam]\nmax_shape_modes = 0\n", ("fit-aam",), "max_shape_modes must be 1 <= value"),
])
def test_config_counts_are_whole_numbers_in_range(tmp_path, toml, args, match):
    cfg = tmp_path / "c.toml"
    cfg.write_text(toml)
    _refused(tmp_path / "o", "--config", cfg, *args, match=match)


# --------------------------------------------------------------------- damaged headers


def test_a_non_string_schema_or_damaged_header_is_an_artefact_error(tmp_path):
    for key, value in (("schema", 5), ("schema", np.arange(3)), ("schema_version", "x"),
                       ("inputs", "{not json")):
        path = write_artefact(tmp_path / f"{key}{np.ndim(value)}.h5", "emoreact.test",
                              {"x": np.zeros(2)})
        with h5py.File(path, "r+") as f:
            f.attrs[key] = value
        with pytest.raises(ArtefactError):
            read_artefact(path, "emoreact.test")


# -------------------------------------------------------------------------------- fuzz


def test_fuzz_every_artefact_kind_fails_cleanly(run, tmp_path):
    """Seeded: truncations, random bytes and overwritten byte runs of each artefact the run
    made, fed to the loader of its stage: it loads or raises an EmoreactError, nothing else."""
    from emoreact.pipeline.aam import load_aam
    from emoreact.pipeline.dataset import read_dataset
    from emoreact.pipeline.emotion import load_emotion_model, load_features

    loaders = {"dataset.h5": read_dataset, "aam.h5": load_aam, "features.h5": load_features,
               "model.h5": load_emotion_model}
    rng = np.random.default_rng(10)
    for name, load in loaders.items():
        data = (run / name).read_bytes()
        for k in range(8):
            bad = bytearray(data)
            if k < 3:
                bad = bad[: int(rng.integers(0, len(data)))]
            elif k == 3:
                bad = bytearray(rng.bytes(len(data) // 4))
            else:  # overwrite a run of bytes past the superblock (data and metadata alike)
                at = int(rng.integers(512, len(data) - 64))
                bad[at:at + 32] = rng.bytes(32)
            path = tmp_path / f"{k}_{name}"
            path.write_bytes(bytes(bad))
            try:
                load(path)
            except EmoreactError as exc:
                assert str(path) in str(exc), exc


def test_fit_aam_stopped_after_aam_h5_redraws_its_figures_on_rerun(out):
    (out / "aam_model.png").unlink()  # as if killed between aam.h5 and its figure
    res = _run(out, "fit-aam")
    assert res.exit_code == 0, res.stderr
    assert (out / "aam_model.png").is_file() and (out / "aam_fits.png").is_file()
