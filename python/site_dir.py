"""Prints the directory under PREFIX where this interpreter finds installed packages.

    python3 python/site_dir.py /usr/local   ->  lib/python3.11/dist-packages (Debian), i.e.
    /usr/local/lib/python3.11/dist-packages
"""
import sys
import sysconfig

prefix = sys.argv[1].rstrip("/") or "/"
scheme = sysconfig.get_default_scheme()
if scheme == "posix_local":
    # Debian's default scheme installs under {base}/local: /usr/local is that scheme with base /usr.
    if prefix.endswith("/local"):
        base = prefix[: -len("/local")] or "/"
    else:
        scheme, base = "posix_prefix", prefix
else:
    base = prefix
path = sysconfig.get_path("platlib", scheme, vars={"base": base, "platbase": base})
# Relative to the prefix when under it, so `cmake --install --prefix DIR` moves it along.
if path.startswith(prefix.rstrip("/") + "/"):
    path = path[len(prefix.rstrip("/")) + 1:]
print(path)
