#!/usr/bin/env bash
# `pip install --no-build-isolation --no-index ./python` into a fresh virtual environment (as
# the README says, offline, with Debian's pip and setuptools), then import the package from
# another folder and fill a file with it.
# Usage: pip_install_test.sh SOURCE_DIR PYTHON DATA_FILE STAGE PIP_BUILD_DIR VERSION
set -euo pipefail
source=$1 python=$2 data=$3 stage=$4 pip_build=$5 version=$6
fail() { echo "FAIL: $*"; exit 1; }
rm -rf "$stage"
mkdir -p "$stage/elsewhere"
"$python" -m venv --system-site-packages "$stage/venv" || fail "python3 -m venv failed"
cd "$source"
# -DMARKERFILL_WERROR=ON: the flags of scripts/build, so ccache serves the objects it compiled.
MARKERFILL_BUILD_DIR="$pip_build" CMAKE_ARGS="-DMARKERFILL_WERROR=ON" "$stage/venv/bin/pip" install --no-build-isolation --no-index \
  --no-cache-dir --quiet ./python || fail "pip install ./python failed"
rm -rf python/build python/markerfill.egg-info  # pip's in-tree build leftovers
cd "$stage/elsewhere"
"$stage/venv/bin/python" -B - "$data" "$stage/venv" "$version" <<'PY'
import os, sys
data, venv, version = sys.argv[1:]
import markerfill
assert os.path.realpath(markerfill.__file__).startswith(os.path.realpath(venv)), markerfill.__file__
assert markerfill.__version__ == version, markerfill.__version__
assert markerfill.wire.MarkerState.OBSERVED == 1  # the wire decoder came along
result = markerfill.fill(markerfill.read(data))
assert result.report["filled_samples"] > 0
try:
    markerfill.read("no such file.c3d")
except FileNotFoundError:
    pass
else:
    raise AssertionError("a missing file did not raise FileNotFoundError")
print("pip-installed", markerfill.__file__, markerfill.__version__,
      "filled", result.report["filled_samples"])
PY
shown=$("$stage/venv/bin/pip" show markerfill)
grep -qx "Version: $version" <<<"$shown" || fail "pip show: not version $version: $shown"
