"""The gap policy (max_gap_s=, edges=) in Python: the same samples as `markerfill fill
--max-gap / --edges`, reported in the same terms, and never a valid sample where no marker is
seen; an array without units= that looks like metres is refused."""

import numpy as np
import pytest

import markerfill


def cli_fill(cli, tmp_path, path, flags):
    out = tmp_path / "cli.csv"
    done = cli("fill", path, out, *flags)
    assert done.returncode == 0, done.stderr
    return markerfill.read(out), done.stderr.strip().splitlines()[-1]


@pytest.mark.parametrize("flags,kwargs", [
    ([], {}),
    (["--max-gap", "0.1"], {"max_gap_s": 0.1}),
    (["--edges", "fill", "--max-gap", "0.2"], {"edges": "fill", "max_gap_s": 0.2}),
])
def test_policy_equals_cli(cli, tmp_path, data_dir, flags, kwargs):
    path = data_dir / "ktk_derrick_tennis-serve-nan.c3d"
    expected, summary = cli_fill(cli, tmp_path, path, flags)
    result = markerfill.fill(markerfill.read(path), **kwargs)
    np.testing.assert_array_equal(result.positions, expected.positions)
    np.testing.assert_array_equal(result.states, expected.states)
    report = result.report
    assert report["edges"] == kwargs.get("edges", "leave")
    assert report["max_gap_s"] == kwargs.get("max_gap_s")
    assert report["left_missing_samples"] == (report["edge_gap_samples"] +
                                              report["long_gap_samples"] +
                                              report["empty_frame_samples"])
    # The summary line says the same choices and counts.
    assert f"edges {report['edges']}" in summary
    assert f"{report['left_missing_samples']} samples left missing" in summary
    assert f"{report['filled_samples']} samples filled" in summary
    if "max_gap_s" in kwargs:
        assert report["long_gap_samples"] > 0


def test_empty_trailing_frames_stay_missing(data_dir):
    trial = markerfill.read(data_dir / "btk_optitrack_mocap36.c3d")
    seen = ~np.isnan(trial.positions).any(axis=2)
    empty = ~seen.any(axis=1)
    assert empty[-1], "the recording ends in frames with no marker seen"
    for edges in ("leave", "fill"):
        result = markerfill.fill(trial, edges=edges)
        assert (result.states[empty] == markerfill.State.MISSING).all()
        assert np.isnan(result.positions[empty]).all()
        counts = [(result.states == s).sum() for s in markerfill.State]
        assert sum(counts) == result.states.size
        assert (result.states == markerfill.State.MISSING).sum() == \
            result.report["left_missing_samples"]


def test_policy_is_refused_with_a_lag(data_dir):
    trial = markerfill.read(data_dir / "c3dorg-sample01_Eb015pr.c3d")
    with pytest.raises(markerfill.Error, match="^edges applies"):
        markerfill.fill(trial, lag=10, edges="leave")
    with pytest.raises(markerfill.Error, match="^max_gap_s applies"):
        markerfill.fill(trial, lag=10, max_gap_s=0.5)
    with pytest.raises(markerfill.Error, match="^edges must be fill or leave"):
        markerfill.fill(trial, edges="both")
    assert markerfill.fill(trial, lag=10).report["edges"] is None


def test_metre_scale_array_needs_units(data_dir):
    trial = markerfill.read(data_dir / "ktk_derrick_tennis-serve-nan.c3d")
    assert trial.units == "m"
    with pytest.raises(markerfill.Error, match="units='m'"):
        markerfill.fill(trial.positions.copy(), rate=trial.rate)
    # Said explicitly, either unit is accepted; a Trial carries its own.
    in_m = markerfill.fill(trial.positions.copy(), rate=trial.rate, units="m")
    np.testing.assert_array_equal(in_m.positions, markerfill.fill(trial).positions)
    markerfill.fill(trial.positions.copy(), rate=trial.rate, units="mm")
    # A millimetre array passes without units=.
    markerfill.fill(trial.positions * 1000.0, rate=trial.rate)
