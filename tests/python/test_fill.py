"""markerfill.fill against the `markerfill fill` binary on bundled files: the CLI writes a CSV
(shortest round-trip text, so exact), the binding must give the same numbers bit for bit."""

import numpy as np
import pytest

import markerfill

# (file, CLI flags, the same as fill() keywords)
CASES = [
    ("c3dorg-sample01_Eb015pr.c3d", [], {}),                         # mm, offline defaults
    ("ktk_derrick_tennis-serve-nan.c3d", [], {}),                    # metres
    ("mogapfill_gait-raw.csv", [], {}),                              # CSV, no unit: mm assumed
    ("ktk_derrick_tennis-serve-nan.c3d", ["--lag", "10", "--warmup", "200"],
     {"lag": 10, "warmup": 200}),                                    # the streaming computation
    ("c3dorg-sample01_Eb015pr.c3d", ["--lag", "25"], {"lag": 25}),   # default warm-up (2 s)
    ("c3dorg-sample01_Eb015pr.c3d", ["--rank", "6", "--model-estimate"],
     {"rank": 6, "model_estimate": True}),
    ("c3dorg-sample01_Eb015pr.c3d", ["--method", "exemplar"], {"method": "exemplar"}),
]


def cli_fill(cli, tmp_path, path, flags):
    out = tmp_path / "cli.csv"
    done = cli("fill", path, out, "-q", *flags)
    assert done.returncode == 0, done.stderr
    return markerfill.read(out)


@pytest.mark.parametrize("name,flags,kwargs", CASES, ids=[f"{c[0]}{''.join(c[1])}" for c in CASES])
def test_fill_equals_cli(cli, tmp_path, data_dir, name, flags, kwargs):
    path = data_dir / name
    expected = cli_fill(cli, tmp_path, path, flags)
    trial = markerfill.read(path)
    with pytest.warns(UserWarning, match="no length unit") if not trial.units else _no_warning():
        result = markerfill.fill(trial, **kwargs)

    assert result.positions.shape == (trial.frame_count, trial.marker_count, 3)
    assert result.states.shape == result.sd.shape == (trial.frame_count, trial.marker_count)
    # Something was filled, else the comparison proves little.
    assert (result.states == markerfill.State.FILLED).sum() > 0
    np.testing.assert_array_equal(result.positions, expected.positions)
    np.testing.assert_array_equal(result.states, expected.states)
    np.testing.assert_array_equal(result.sd, expected.sd)


class _no_warning:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_array_input_equals_trial_input(data_dir):
    trial = markerfill.read(data_dir / "c3dorg-sample01_Eb015pr.c3d")
    assert trial.units == "mm"
    from_trial = markerfill.fill(trial, lag=20)
    from_array = markerfill.fill(trial.positions.copy(), rate=trial.rate, lag=20)
    np.testing.assert_array_equal(from_trial.positions, from_array.positions)
    np.testing.assert_array_equal(from_trial.sd, from_array.sd)


def test_units_scale_like_the_cli(data_dir):
    # The same data in metres and in millimetres: the engine works in mm, so the fills agree up
    # to the unit (rounding aside).
    trial = markerfill.read(data_dir / "ktk_derrick_tennis-serve-nan.c3d")
    assert trial.units == "m"
    in_m = markerfill.fill(trial)
    in_mm = markerfill.fill(trial.positions * 1000.0, rate=trial.rate, units="mm")
    np.testing.assert_array_equal(in_m.states, in_mm.states)
    np.testing.assert_allclose(in_m.positions * 1000.0, in_mm.positions, rtol=0, atol=1e-6)


def test_report_and_result_fields(data_dir):
    trial = markerfill.read(data_dir / "c3dorg-sample01_Eb015pr.c3d")
    result = markerfill.fill(trial)
    assert result.report["rank"] >= 1
    filled = np.isin(result.states, [markerfill.State.FILLED, markerfill.State.COASTED])
    assert result.report["filled_samples"] == int(filled.sum())
    # Observed samples pass through unchanged; filled ones have a finite 1-sigma.
    observed = result.states == markerfill.State.OBSERVED
    np.testing.assert_array_equal(result.positions[observed], trial.positions[observed])
    assert np.isfinite(result.sd[filled]).all()
    assert np.isnan(result.sd[observed]).all()
    assert result.positions.flags["C_CONTIGUOUS"] and result.positions.dtype == np.float64


def test_exemplar_method_names_its_predictor(data_dir):
    trial = markerfill.read(data_dir / "c3dorg-sample01_Eb015pr.c3d")
    result = markerfill.fill(trial, method="exemplar")
    filled = result.states == markerfill.State.FILLED
    assert filled.sum() > 0
    exemplar = (result.predictors & markerfill.Predictor.EXEMPLAR) != 0
    assert exemplar.sum() > 0
    assert not (exemplar & ~filled).any()
    with pytest.raises(Exception, match="exemplar"):
        markerfill.fill(trial, method="nearest")
