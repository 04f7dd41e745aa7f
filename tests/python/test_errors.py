"""Bad input raises markerfill.Error with the one-line message the CLI prints, the flags it names
spelled as the Python arguments; a missing file raises FileNotFoundError."""

import errno

import numpy as np
import pytest

import markerfill

PREFIX = "markerfill fill: "


def cli_message(cli, *args):
    done = cli("fill", *args)
    assert done.returncode != 0
    line = done.stderr.strip().splitlines()[-1]
    assert line.startswith(PREFIX), done.stderr
    return line[len(PREFIX):]


def test_missing_file(tmp_path):
    missing = tmp_path / "nothing.c3d"
    with pytest.raises(FileNotFoundError) as error:
        markerfill.read(missing)
    assert error.value.errno == errno.ENOENT and error.value.filename == str(missing)
    with pytest.raises(FileNotFoundError):
        markerfill.evaluate(tmp_path / "nothing.trc")


def test_unknown_extension(cli, tmp_path):
    path = tmp_path / "data.xyz"
    path.write_text("1,2,3\n")
    expected = cli_message(cli, path, tmp_path / "out.csv", "-q")
    with pytest.raises(markerfill.Error) as error:
        markerfill.read(path)
    assert str(error.value) == expected


def test_bad_tolerance(cli, tmp_path, data_dir):
    path = data_dir / "c3dorg-sample01_Eb015pr.c3d"
    expected = cli_message(cli, path, tmp_path / "out.csv", "-q", "--tol", "2")
    with pytest.raises(markerfill.Error) as error:
        markerfill.fill(markerfill.read(path), tol=2.0)
    assert expected == "--tol must be in (0, 1)"
    assert str(error.value) == "tol must be in (0, 1)"


def test_unknown_unit(cli, tmp_path, data_dir):
    path = data_dir / "mogapfill_gait-raw.csv"
    expected = cli_message(cli, path, tmp_path / "out.csv", "-q", "--units", "furlong")
    with pytest.raises(markerfill.Error) as error:
        markerfill.fill(markerfill.read(path, units="furlong"))
    # The CLI names the file; the binding fills an array, which it calls "positions".
    assert expected.endswith(str(error.value).split(": ", 1)[1])


def test_bad_shape_and_options():
    with pytest.raises(markerfill.Error, match=r"\(frames, markers, 3\)"):
        markerfill.fill(np.zeros((10, 4)))
    with pytest.raises(markerfill.Error, match="^rank must be > 0$"):
        markerfill.fill(np.zeros((10, 2, 3)), rank=0)
    with pytest.raises(markerfill.Error, match="^method must be "):
        markerfill.fill(np.zeros((10, 2, 3)), method="magic")


@pytest.mark.parametrize("kwargs, message", [
    (dict(max_gap_s=-1.0), "max_gap_s must be a number of seconds > 0"),
    (dict(edges="both"), "edges must be fill or leave, not 'both'"),
    (dict(lag=10, edges="fill"), "edges applies to the offline fill; with lag every gap"),
    (dict(sigma_r=0.0), "sigma_r must be > 0"),
    (dict(rank=3, tol=0.01), "tol excludes rank"),
    (dict(process_noise="big"), "process_noise must be std or var, not 'big'"),
])
def test_messages_name_python_arguments_not_cli_flags(kwargs, message):
    positions = np.random.default_rng(0).uniform(100, 1000, (50, 3, 3))
    with pytest.raises(markerfill.Error) as error:
        markerfill.fill(positions, 100.0, units="mm", **kwargs)
    assert str(error.value).startswith(message), str(error.value)
    assert "--" not in str(error.value)


def test_evaluate_messages_name_python_arguments(data_dir):
    with pytest.raises(markerfill.Error) as error:
        markerfill.evaluate(data_dir / "c3dorg-sample01_Eb015pr.c3d", gaps="soon")
    assert str(error.value).startswith("gaps: 'soon'"), str(error.value)


def test_fill_out_of_memory_is_memory_error_not_abort():
    """A std::bad_alloc in one of the fill's worker threads reaches Python as MemoryError after
    the other threads are joined (before issue 19 it called std::terminate). The fill runs in a
    child interpreter under a 700 MiB address-space limit (RLIMIT_AS, as `prlimit --as`)."""
    import resource
    import subprocess
    import sys
    script = (
        "import numpy as np, markerfill\n"
        "x = np.random.default_rng(1).uniform(0, 1000, (40, 800, 3))\n"
        "x[::2, 0, :] = np.nan\n"
        "try:\n"
        "    markerfill.fill(x, 100.0, units='mm')\n"
        "    print('filled')\n"
        "except MemoryError:\n"
        "    print('MemoryError')\n")
    limit = 700 << 20

    def limit_address_space():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, preexec_fn=limit_address_space)
    if "ASan" in done.stderr or "AddressSanitizer" in done.stderr:
        pytest.skip("sanitizer build: RLIMIT_AS leaves no room for the shadow memory")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "MemoryError", done.stdout + done.stderr
