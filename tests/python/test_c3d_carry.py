"""A C3D written back from a trial read from C3D keeps the file: analog data, events and the
parameter section; only the filled point samples change."""

import struct

import numpy as np

import markerfill


def layout(data):
    """Intel-float header facts from the raw bytes (independent of markerfill)."""
    points, analog_words = struct.unpack_from("<HH", data, 2)
    data_start = (struct.unpack_from("<H", data, 16)[0] - 1) * 512
    frame_bytes = (4 * points + analog_words) * 4
    return points, analog_words, data_start, frame_bytes


def test_trial_exposes_analog_events_and_parameters(data_dir):
    trial = markerfill.read(data_dir / "c3dorg-sample01_Eb015pr.c3d")
    raw = (data_dir / "c3dorg-sample01_Eb015pr.c3d").read_bytes()
    assert trial.c3d_source == raw
    points, analog_words, data_start, _ = layout(raw)
    assert trial.analog.shape[1] == 16
    assert trial.analog.shape[0] * 16 == 450 * analog_words
    assert trial.analog_rate > 0
    assert len(trial.analog_labels) == 16
    assert [e[1] for e in trial.events] == ["RIC", "RHS", "RTO"]
    np.testing.assert_allclose([e[2] for e in trial.events], [2.72, 5.40, 7.32], rtol=1e-6)
    assert trial.c3d_parameters == raw[512:data_start]


def test_write_of_a_filled_c3d_keeps_everything_else(tmp_path, data_dir, cli):
    source = data_dir / "c3dorg-sample01_Eb015pr.c3d"
    trial = markerfill.read(source)
    # edges="fill": the edge gaps too, so that every missing sample is rewritten.
    filled = trial.with_fill(markerfill.fill(trial, edges="fill"))
    out = tmp_path / "filled.c3d"
    markerfill.write(out, filled)
    before, after = source.read_bytes(), out.read_bytes()
    assert len(after) == len(before)
    points, analog_words, data_start, frame_bytes = layout(before)
    assert after[:data_start] == before[:data_start]  # header and parameter section
    changed = 0
    for f in range(450):
        base = data_start + f * frame_bytes
        analog = slice(base + 16 * points, base + frame_bytes)
        assert after[analog] == before[analog]
        for p in range(points):
            sample = slice(base + 16 * p, base + 16 * p + 16)
            if after[sample] != before[sample]:
                changed += 1
                assert struct.unpack_from("<f", before, base + 16 * p + 12)[0] < 0
                assert struct.unpack_from("<f", after, base + 16 * p + 12)[0] == 0.0
    assert changed == 226  # every missing sample of Eb015pr is filled
    assert after[data_start + 450 * frame_bytes:] == before[data_start + 450 * frame_bytes:]

    back = markerfill.read(out)
    np.testing.assert_array_equal(back.analog, trial.analog)
    assert back.events == trial.events
    np.testing.assert_array_equal(back.positions, filled.positions.astype(np.float32))

    # The command line writes the same file.
    assert cli("fill", "-q", "--edges", "fill", source, tmp_path / "cli.c3d").returncode == 0
    assert (tmp_path / "cli.c3d").read_bytes() == after


def test_a_trial_without_c3d_source_gets_a_minimal_file(tmp_path, data_dir):
    trial = markerfill.read(data_dir / "btk_sprint-motion.trc")
    assert trial.c3d_source is None and trial.analog is None and trial.events == []
    markerfill.write(tmp_path / "sprint.c3d", trial)
    back = markerfill.read(tmp_path / "sprint.c3d")
    assert back.analog.size == 0 and back.events == []
    np.testing.assert_array_equal(back.positions, trial.positions.astype(np.float32))
