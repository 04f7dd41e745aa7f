"""markerfill.read / write round trips through every format."""

import numpy as np
import pytest

import markerfill


def test_read_c3d_fields(data_dir):
    trial = markerfill.read(data_dir / "c3dorg-sample01_Eb015pr.c3d")
    assert trial.positions.shape == (450, 26, 3)
    assert trial.positions.dtype == np.float64 and trial.positions.flags["C_CONTIGUOUS"]
    assert len(trial.labels) == 26 and trial.rate == 50.0 and trial.units == "mm"
    assert int(np.isnan(trial.positions).any(axis=2).sum()) == 226  # tests/data/README.md


def test_read_csv_takes_units_only_where_the_file_has_none(data_dir):
    assert markerfill.read(data_dir / "mogapfill_gait-raw.csv").units == ""
    assert markerfill.read(data_dir / "mogapfill_gait-raw.csv", units="cm").units == "cm"
    assert markerfill.read(data_dir / "ktk_derrick_tennis-serve.c3d", units="cm").units == "m"


@pytest.mark.parametrize("suffix", [".csv", ".trc", ".c3d"])
def test_round_trip_of_a_filled_trial(tmp_path, data_dir, suffix):
    # Eb015pr stores Intel floats, so C3D keeps these values exactly too.
    trial = markerfill.read(data_dir / "c3dorg-sample01_Eb015pr.c3d")
    filled = trial.with_fill(markerfill.fill(trial))
    path = tmp_path / f"out{suffix}"
    markerfill.write(path, filled)
    back = markerfill.read(path, units="mm")
    assert back.labels == trial.labels
    assert back.rate == trial.rate
    if suffix == ".c3d":
        np.testing.assert_array_equal(back.positions, filled.positions.astype(np.float32))
    else:
        np.testing.assert_array_equal(back.positions, filled.positions)
    if suffix == ".csv":  # CSV carries states and sd
        np.testing.assert_array_equal(back.states, filled.states)
        np.testing.assert_array_equal(back.sd, filled.sd)


def test_write_a_trial_built_from_arrays(tmp_path):
    rng = np.random.default_rng(3)
    positions = rng.normal(size=(20, 2, 3)) * 100.0
    positions[4:7, 1, :] = np.nan
    trial = markerfill.Trial(positions=positions, labels=["A", "B"], rate=100.0, units="mm")
    markerfill.write(tmp_path / "a.csv", trial)
    back = markerfill.read(tmp_path / "a.csv", units="mm")
    np.testing.assert_array_equal(back.positions, positions)
    np.testing.assert_array_equal(back.marker("B"), positions[:, 1, :])


def test_write_rejects_mismatched_fields(tmp_path):
    trial = markerfill.Trial(positions=np.zeros((3, 2, 3)), labels=["A"], rate=10.0)
    with pytest.raises(markerfill.Error):
        markerfill.write(tmp_path / "bad.csv", trial)
