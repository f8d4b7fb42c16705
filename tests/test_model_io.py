"""Model files: round trip, versions, corruption, wrong scenario or config."""

import json
import zipfile

import numpy as np
import pytest

from pdmp._model_io import ModelFileError, load_model, save_model
from pdmp._primitive import learn_primitive
from tests.test_pdmp import bump_demos


@pytest.fixture(scope="module")
def primitive():
    times, demos = bump_demos([0.2, 0.5, 0.9])
    return learn_primitive(times, demos, np.array([[0.2], [0.5], [0.9]]), n_steps=201)


@pytest.fixture
def model_file(tmp_path, primitive):
    return save_model(tmp_path / "m.npz", primitive, "hurdle-2d", "abc123", ["x", "y"], ["height"])


def test_round_trip_gives_identical_plans(model_file, primitive):
    loaded, meta = load_model(model_file, "hurdle-2d", "abc123")
    assert meta["format_version"] == 1 and meta["state_names"] == ["x", "y"]
    a = primitive.plan(np.array([0.37]), np.zeros(2), np.array([3.0, 0.0]))
    b = loaded.plan(np.array([0.37]), np.zeros(2), np.array([3.0, 0.0]))
    assert np.array_equal(a.positions, b.positions)
    assert a.gp_variance == pytest.approx(b.gp_variance)


def test_wrong_scenario_or_config_is_refused(model_file):
    with pytest.raises(ModelFileError, match="scenario 'hurdle-2d', not 'tracks'"):
        load_model(model_file, "tracks")
    with pytest.raises(ModelFileError, match="another configuration"):
        load_model(model_file, "hurdle-2d", "other")


def test_truncated_file_is_refused(model_file):
    data = model_file.read_bytes()
    model_file.write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelFileError, match="truncated or corrupted"):
        load_model(model_file)


def test_flipped_bytes_are_detected(model_file, tmp_path):
    # rewrite one array with altered values but a valid zip: only the checksum can tell
    with zipfile.ZipFile(model_file) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    name = "pdmp.style_matrix.npy"
    raw = bytearray(members[name])
    raw[-3] ^= 0xFF
    members[name] = bytes(raw)
    tampered = tmp_path / "tampered.npz"
    with zipfile.ZipFile(tampered, "w") as archive:
        for key, value in members.items():
            archive.writestr(key, value)
    with pytest.raises(ModelFileError, match="checksum"):
        load_model(tampered)


def test_other_format_version_is_refused(model_file, tmp_path):
    with np.load(model_file) as archive:
        arrays = {k: archive[k] for k in archive.files}
    meta = json.loads(arrays["meta"].tobytes())
    meta["format_version"] = 99
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    other = tmp_path / "v99.npz"
    np.savez(other, **arrays)
    with pytest.raises(ModelFileError, match="format version 99"):
        load_model(other)


def test_missing_file_and_not_a_model(tmp_path):
    with pytest.raises(ModelFileError, match="no such model file"):
        load_model(tmp_path / "nope.npz")
    np.savez(tmp_path / "plain.npz", a=np.zeros(3))
    with pytest.raises(ModelFileError, match="no metadata"):
        load_model(tmp_path / "plain.npz")
