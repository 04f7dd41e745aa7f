#!/usr/bin/env bash
# `cmake --install BUILD --prefix STAGE/prefix`, then run what was installed from another folder:
# both programs, a fill, the viewer serving its page from the installed share/markerfill/web,
# and `import markerfill` from the installed site-packages.
# Usage: install_test.sh BUILD_DIR PYTHON SITE_DIR_UNDER_PREFIX DATA_FILE STAGE VERSION
set -euo pipefail
build=$1 python=$2 site=$3 data=$4 stage=$5 version=$6
fail() { echo "FAIL: $*"; exit 1; }
rm -rf "$stage"
mkdir -p "$stage/elsewhere"
prefix="$stage/prefix"
cmake --install "$build" --prefix "$prefix" >/dev/null
case "$site" in /*) fail "site dir $site is not under the prefix" ;; esac
dir="$prefix/$site"
cd "$stage/elsewhere"

for program in markerfill markerfilld; do
  test -x "$prefix/bin/$program" || fail "no $prefix/bin/$program"
  help=$("$prefix/bin/$program" --help) || fail "$program --help failed"
  grep -qi "usage" <<<"$help" || fail "$program --help printed no usage"
done
for program in markerfill markerfilld; do
  [ "$("$prefix/bin/$program" --version)" = "$program $version" ] || fail "$program --version"
done
# Manual pages, when the build made them (help2man installed: cmake/ManPages.cmake).
if [ -f "$build/man/markerfill.1" ]; then
  man1="$prefix/share/man/man1"
  for page in markerfilld markerfill markerfill-fill markerfill-evaluate markerfill-replay \
              markerfill-record markerfill-view markerfill-bridge-natnet markerfill-serve-qtm; do
    test -s "$man1/$page.1" || fail "no manual page $man1/$page.1"
  done
  grep -qF '\-\-max\-gap' "$man1/markerfill-fill.1" || fail "markerfill-fill.1 has no --max-gap"
  grep -qF 'markerfill-fill \- ' "$man1/markerfill-fill.1" || fail "markerfill-fill.1 NAME"
  if command -v man >/dev/null; then
    rendered=$(MANWIDTH=100 man -l "$man1/markerfill-fill.1" 2>/dev/null)
    grep -q "SYNOPSIS" <<<"$rendered" || fail "markerfill-fill.1 does not render"
    grep -q "markerfill fill \[OPTIONS\]" <<<"$rendered" || fail "markerfill-fill.1 synopsis"
  fi
  echo "manual pages installed in $man1"
fi
"$prefix/bin/markerfill" fill "$data" filled.csv -q || fail "installed markerfill fill failed"
test -s filled.csv || fail "installed markerfill fill wrote nothing"

web="$prefix/share/markerfill/web"
test -f "$web/index.html" || fail "no $web/index.html"
if [ -f "$web/node_modules/three/build/three.module.js" ]; then
  "$prefix/bin/markerfill" view "$data" --http 127.0.0.1:0 >view.out 2>view.err &
  viewer=$!
  trap 'kill $viewer 2>/dev/null || true' EXIT
  url=""
  for _ in $(seq 100); do
    url=$(sed -n 's/.*serving \(http:[^ ]*\) .*/\1/p' view.out)
    [ -n "$url" ] && break
    kill -0 $viewer 2>/dev/null || fail "markerfill view exited: $(cat view.err)"
    sleep 0.1
  done
  [ -n "$url" ] || fail "markerfill view printed no address"
  "$python" - "$url" "$web" <<'PY'
import sys, urllib.request
url, web = sys.argv[1], sys.argv[2]
for path in ("", "node_modules/three/build/three.module.js"):
    with urllib.request.urlopen(url + path, timeout=10) as reply:
        body = reply.read()
    with open(f"{web}/{path or 'index.html'}", "rb") as f:
        assert body == f.read(), f"{path or 'index.html'} is not the installed file"
print("viewer serves", url, "from", web)
PY
  kill $viewer
  wait $viewer 2>/dev/null || true
  trap - EXIT
else
  # Without three.js (no npm packages here) the viewer still has to look in the installed folder.
  if "$prefix/bin/markerfill" view "$data" --http 127.0.0.1:0 >view.out 2>view.err; then
    fail "markerfill view ran without three.js"
  fi
  grep -qF "'$web'" view.err || fail "markerfill view did not look in $web: $(cat view.err)"
  echo "viewer looks in $web (three.js not installed in this tree: page not fetched)"
fi

test -f "$dir/markerfill/__init__.py" || fail "nothing installed in $dir"
PYTHONPATH="$dir" "$python" -B - "$data" "$dir" "$version" <<'PY'
import sys, markerfill
data, site, version = sys.argv[1:]
assert markerfill.__file__.startswith(site), markerfill.__file__
assert markerfill.__version__ == version, markerfill.__version__
result = markerfill.fill(markerfill.read(data))
print("installed", markerfill.__file__, markerfill.__version__,
      "filled", result.report["filled_samples"])
assert result.report["filled_samples"] > 0
PY
