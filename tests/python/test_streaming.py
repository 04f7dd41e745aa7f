"""markerfill.StreamingFiller frame by frame equals `markerfill fill --lag` (the daemon's
computation over a whole file)."""

import numpy as np
import pytest

import markerfill


def stream_whole_trial(trial, **kwargs):
    filler = markerfill.StreamingFiller(trial.marker_count, trial.rate, units=trial.units,
                                        **kwargs)
    shape = trial.positions.shape
    positions = np.full(shape, np.nan)
    states = np.full(shape[:2], 255, dtype=np.uint8)
    sd = np.full(shape[:2], np.nan)
    order = []
    lives = 0

    def take(frames):
        for f in frames:
            order.append(f.index)
            positions[f.index] = f.positions
            states[f.index] = f.states
            sd[f.index] = f.sd

    for t in range(trial.frame_count):
        live, smoothed = filler.push(trial.positions[t])
        assert live.index == t
        assert live.positions.shape == (trial.marker_count, 3)
        lives += 1
        take(smoothed)
    take(filler.flush())
    assert order == list(range(trial.frame_count))  # one smoothed frame each, in order
    assert lives == trial.frame_count
    return filler, positions, states, sd


@pytest.mark.parametrize("name,lag,warmup", [
    ("ktk_derrick_tennis-serve-nan.c3d", 10, 200),
    ("c3dorg-sample01_Eb015pr.c3d", 30, None),
])
def test_streaming_equals_cli_lag(cli, tmp_path, data_dir, name, lag, warmup):
    path = data_dir / name
    flags = ["--lag", lag] + (["--warmup", warmup] if warmup else [])
    out = tmp_path / "cli.csv"
    done = cli("fill", path, out, "-q", *flags)
    assert done.returncode == 0, done.stderr
    expected = markerfill.read(out)

    trial = markerfill.read(path)
    filler, positions, states, sd = stream_whole_trial(trial, lag=lag, warmup=warmup)
    assert filler.rank is not None and filler.lag == lag
    assert (states == markerfill.State.FILLED).sum() > 0
    np.testing.assert_array_equal(positions, expected.positions)
    np.testing.assert_array_equal(states, expected.states)
    np.testing.assert_array_equal(sd, expected.sd)


def test_warm_up_frames_pass_through(data_dir):
    trial = markerfill.read(data_dir / "c3dorg-sample01_Eb015pr.c3d")
    filler = markerfill.StreamingFiller(trial.marker_count, trial.rate, lag=5, warmup=50)
    live, smoothed = filler.push(trial.positions[0])
    assert live.warming_up and live.model_version == 0 and smoothed == []
    assert filler.rank is None
    assert set(np.unique(live.states)) <= {markerfill.State.OBSERVED, markerfill.State.MISSING}


def test_bad_frame_shape_raises(data_dir):
    filler = markerfill.StreamingFiller(4, 100.0, lag=5)
    with pytest.raises(markerfill.Error, match=r"frame must be a \(4, 3\) array"):
        filler.push(np.zeros((5, 3)))
