"""The artefact contract: round trip, schema checks, atomic writes, resume support."""

import os

import h5py
import numpy as np
import pytest

from emoreact.pipeline import artefacts
from emoreact.pipeline.artefacts import (
    file_sha256, is_current, open_artefact, read_artefact, read_header, write_artefact)
from emoreact.pipeline.errors import ArtefactError


def _arrays(rng):
    return {
        "images": rng.integers(0, 256, (5, 64, 64), dtype=np.uint8),
        "landmarks": rng.normal(size=(5, 68, 2)).astype(np.float32),
        "group/values": np.arange(7, dtype=np.int32),
        "names": np.array(["a", "bé", "c", "d", "e"]),
    }


def test_round_trip_arrays_attrs_units_and_root_attributes(tmp_path):
    rng = np.random.default_rng(1)
    arrays = _arrays(rng)
    src = tmp_path / "src.h5"
    src.write_bytes(b"input bytes")
    path = write_artefact(tmp_path / "a.h5", "emoreact.test", arrays, schema_version=3,
                          attrs={"markup": "ibug68", "extra": {"k": [1, 2]}, "flag": True},
                          units={"landmarks": "px"}, config={"stage": {"x": 1.5, "name": "q"}},
                          seed=7, inputs=[src])
    art = read_artefact(path, "emoreact.test", 3)
    for name, value in arrays.items():
        np.testing.assert_array_equal(art[name], value)
    assert art["names"].tolist() == ["a", "bé", "c", "d", "e"]
    assert art.units("landmarks") == "px"
    assert art.attrs["markup"] == "ibug68" and art.attrs["extra"] == {"k": [1, 2]}
    assert art.attrs["flag"]
    assert art.seed == 7 and art.schema == "emoreact.test" and art.schema_version == 3
    assert art.inputs == [{"path": str(src), "sha256": file_sha256(src)}]
    assert "[stage]" in art.config and "x = 1.5" in art.config
    assert art.created.endswith("+00:00") and art.emoreact_version


def test_images_are_gzip_chunked_one_image_per_chunk(tmp_path):
    path = write_artefact(tmp_path / "a.h5", "emoreact.test", _arrays(np.random.default_rng(0)))
    with h5py.File(path) as f:
        assert f["images"].compression == "gzip"
        assert f["images"].chunks == (1, 64, 64)
        assert f["group/values"].compression is None


@pytest.mark.parametrize("schema,version,match", [
    ("emoreact.other", 1, "expected schema 'emoreact.other', found 'emoreact.test'"),
    ("emoreact.test", 2, "expected emoreact.test schema_version 2, found 1"),
])
def test_wrong_schema_or_version_names_file_expected_and_found(tmp_path, schema, version, match):
    path = write_artefact(tmp_path / "a.h5", "emoreact.test", {"x": np.zeros(3)})
    with pytest.raises(ArtefactError, match=match) as info:
        read_artefact(path, schema, version)
    assert str(path) in str(info.value)


def test_missing_and_non_hdf5_files_are_artefact_errors(tmp_path):
    with pytest.raises(ArtefactError, match="no such artefact"):
        read_artefact(tmp_path / "none.h5", "emoreact.test")
    bad = tmp_path / "bad.h5"
    bad.write_text("not hdf5")
    with pytest.raises(ArtefactError, match="not a readable HDF5"):
        read_artefact(bad, "emoreact.test")
    plain = tmp_path / "plain.h5"
    with h5py.File(plain, "w") as f:
        f["x"] = 1
    with pytest.raises(ArtefactError, match="no 'schema' attribute"):
        read_artefact(plain, "emoreact.test")


def test_interrupted_write_leaves_no_complete_looking_file(tmp_path, monkeypatch):
    target = tmp_path / "a.h5"
    write_artefact(target, "emoreact.test", {"x": np.arange(3)})
    before = target.read_bytes()

    class Boom(RuntimeError):
        pass

    def explode(*args, **kwargs):
        raise Boom("disk full")

    monkeypatch.setattr(artefacts.os, "replace", explode)
    with pytest.raises(Boom):
        write_artefact(target, "emoreact.test", {"x": np.arange(100)})
    assert target.read_bytes() == before  # the old, complete file is untouched
    assert not (tmp_path / "a.h5.partial").exists()
    monkeypatch.undo()

    # An error while writing datasets (an unstorable array) also leaves nothing behind.
    fresh = tmp_path / "b.h5"
    with pytest.raises(ArtefactError):
        write_artefact(fresh, "emoreact.test", {"ok": np.arange(3), "bad": np.array([object()])})
    assert not fresh.exists() and not (tmp_path / "b.h5.partial").exists()


def test_partial_file_is_never_read_as_the_artefact(tmp_path):
    partial = tmp_path / "a.h5.partial"
    partial.write_bytes(b"half")
    with pytest.raises(ArtefactError, match="no such artefact"):
        read_artefact(tmp_path / "a.h5", "emoreact.test")


def test_is_current_tracks_config_seed_and_input_hashes(tmp_path):
    src = tmp_path / "in.bin"
    src.write_bytes(b"1")
    cfg = {"stage": {"k": 1}}
    out = write_artefact(tmp_path / "o.h5", "emoreact.test", {"x": np.zeros(2)}, config=cfg,
                         seed=3, inputs=[src])
    assert is_current(out, "emoreact.test", cfg, [src], seed=3)
    assert not is_current(out, "emoreact.test", {"stage": {"k": 2}}, [src], seed=3)
    assert not is_current(out, "emoreact.test", cfg, [src], seed=4)
    assert not is_current(out, "emoreact.other", cfg, [src], seed=3)
    src.write_bytes(b"2")
    assert not is_current(out, "emoreact.test", cfg, [src], seed=3)
    assert not is_current(tmp_path / "missing.h5", "emoreact.test", cfg, [src], seed=3)


def test_open_artefact_reads_rows_lazily(tmp_path):
    arrays = _arrays(np.random.default_rng(2))
    path = write_artefact(tmp_path / "a.h5", "emoreact.test", arrays, units={"landmarks": "px"})
    with open_artefact(path, "emoreact.test") as art:
        assert art.shape("images") == (5, 64, 64)
        np.testing.assert_array_equal(art.read("images", slice(1, 3)), arrays["images"][1:3])
        assert art.units("landmarks") == "px"
        assert list(art.read("names", slice(0, 2))) == ["a", "bé"]
        with pytest.raises(ArtefactError, match="no dataset 'nope'"):
            art.read("nope")
    assert read_header(path)["schema"] == "emoreact.test"


def test_same_arrays_give_identical_datasets(tmp_path):
    arrays = _arrays(np.random.default_rng(5))
    a = read_artefact(write_artefact(tmp_path / "a.h5", "emoreact.test", arrays), "emoreact.test")
    b = read_artefact(write_artefact(tmp_path / "b.h5", "emoreact.test", arrays), "emoreact.test")
    for name in arrays:
        np.testing.assert_array_equal(a[name], b[name])
    assert os.path.getsize(tmp_path / "a.h5") > 0
