#!/usr/bin/env bash
# `cmake --install` into a staging directory, then import the installed package from elsewhere
# (not the build tree) and fill a bundled file with it.
# Usage: install_test.sh BUILD_DIR PYTHON SITE_DIR_UNDER_PREFIX PREFIX DATA_FILE STAGE
set -euo pipefail
build=$1 python=$2 site=$3 prefix=$4 data=$5 stage=$6
rm -rf "$stage"
DESTDIR="$stage" cmake --install "$build" >/dev/null
case "$site" in /*) dir="$stage$site" ;; *) dir="$stage$prefix/$site" ;; esac
test -f "$dir/markerfill/__init__.py" || { echo "FAIL: nothing installed in $dir"; exit 1; }
cd "$stage"
PYTHONPATH="$dir" "$python" -B - "$data" "$dir" <<'PY'
import sys, markerfill
assert markerfill.__file__.startswith(sys.argv[2]), markerfill.__file__
trial = markerfill.read(sys.argv[1])
result = markerfill.fill(trial)
print("installed", markerfill.__file__, "filled", result.report["filled_samples"])
assert result.report["filled_samples"] > 0
PY
