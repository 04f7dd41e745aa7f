"""The lab exports (Vicon Nexus CSV, QTM TSV, Motive CSV; layouts in docs/formats.md) through
`markerfill fill` and markerfill.read: a bundled trial written in each layout, filled by the
real CLI, read back. Observed samples come back exactly, gaps come back filled, and the unit,
rate and layout are kept (Motive: markerfill's CSV, which keeps the unit)."""

import numpy as np
import pytest

import markerfill

SOURCE = "ktk_derrick_tennis-serve-nan.c3d"  # has gaps; unit and rate from the file


def source_trial(data_dir, units="mm"):
    trial = markerfill.read(data_dir / SOURCE)
    scale = markerfill._core.millimetres_per_unit(trial.units) / \
        markerfill._core.millimetres_per_unit(units)
    positions = np.round(trial.positions * scale, 3)  # what an export prints
    return markerfill.Trial(positions=positions, labels=[f"Sub:{l}" for l in trial.labels],
                            rate=trial.rate, units=units)


def motive_text(trial):
    """A Motive 1.23 CSV of `trial` as docs.optitrack.com describes it (frames from 0)."""
    n = trial.marker_count
    header = ("Format Version,1.23,Take Name,serve,Take Notes,,Capture Frame Rate,"
              f"{trial.rate:.6f},Export Frame Rate,{trial.rate:.6f},Capture Start Time,"
              "2021-05-06 01.02.03.456 PM,Capture Start Frame,0,Total Frames in Take,"
              f"{trial.frame_count},Total Exported Frames,{trial.frame_count},Rotation Type,"
              "Quaternion,Length Units,Meters,Coordinate Space,Global")
    lines = [header, "",
             ",Type," + ",".join(["Marker"] * 3 * n),
             ",Name," + ",".join(l for l in trial.labels for _ in range(3)),
             ",ID," + ",".join(str(m + 1) for m in range(n) for _ in range(3)),
             ",," + ",".join(["Position"] * 3 * n),
             "Frame,Time (Seconds)," + ",".join(["X,Y,Z"] * n)]
    for f in range(trial.frame_count):
        cells = []
        for m in range(n):
            xyz = trial.positions[f, m]
            cells += ["" if np.isnan(v) else repr(float(v)) for v in xyz]
        lines.append(f"{f},{f / trial.rate:.6f}," + ",".join(cells))
    return "\n".join(lines) + "\n"


def check_filled(original, back):
    observed = ~np.isnan(original.positions).any(axis=2)
    np.testing.assert_array_equal(back.positions[observed], original.positions[observed])
    gaps = ~observed & ~np.isnan(back.positions).any(axis=2)
    assert gaps.sum() > 0, "no gap was filled"
    assert back.labels == original.labels
    assert back.rate == original.rate


@pytest.mark.parametrize("name, first_line", [("serve.csv", "Trajectories"),
                                              ("serve.tsv", "FILE_VERSION\t2.0.0")])
def test_nexus_and_qtm_exports_fill_through_the_cli_in_their_own_layout(cli, tmp_path, data_dir,
                                                                        name, first_line):
    trial = source_trial(data_dir)
    trial.source_format = "Vicon Nexus trajectory CSV" if name.endswith(".csv") else ""
    path = tmp_path / name
    markerfill.write(path, trial)
    assert path.read_text().splitlines()[0] == first_line
    read = markerfill.read(path)
    np.testing.assert_array_equal(read.positions, trial.positions)
    assert (read.units, read.rate) == ("mm", trial.rate)
    out = tmp_path / ("filled_" + name)
    done = cli("fill", path, out, "-q")
    assert done.returncode == 0, done.stderr
    assert out.read_text().splitlines()[0] == first_line  # the layout it came in
    back = markerfill.read(out)
    assert back.units == "mm"
    check_filled(read, back)


def test_motive_export_fills_through_the_cli(cli, tmp_path, data_dir):
    trial = source_trial(data_dir, units="m")
    path = tmp_path / "serve_motive.csv"
    path.write_text(motive_text(trial))
    read = markerfill.read(path)
    assert read.source_format == "OptiTrack Motive CSV"
    assert (read.units, read.rate, read.first_frame) == ("Meters", trial.rate, 0)
    np.testing.assert_array_equal(read.positions, trial.positions)
    out = tmp_path / "filled.csv"
    done = cli("fill", path, out, "-q")
    assert done.returncode == 0, done.stderr
    back = markerfill.read(out)
    assert back.units == "Meters"  # metres stay metres (not read back as mm)
    check_filled(read, back)
    assert (back.states == markerfill.State.FILLED).sum() > 0
