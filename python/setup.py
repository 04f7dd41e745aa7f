"""Builds the markerfill package for pip: the _core extension by the repository's CMake build
(target markerfill_python, nothing else), the wire decoder copied from clients/python.

Environment: MARKERFILL_BUILD_DIR (default <repository>/build-pip) is the CMake build folder,
kept between installs so a second install only relinks; CMAKE_ARGS adds -D options.
"""

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
WIRE_SOURCE = ROOT / "clients" / "python" / "markerfill_client.py"


def project_version() -> str:
    found = re.search(r"project\(markerfill VERSION ([0-9][0-9.]*)",
                      (ROOT / "CMakeLists.txt").read_text())
    if not found:
        sys.exit("setup.py: no `project(markerfill VERSION ...)` in CMakeLists.txt")
    return found.group(1)


class BuildPy(build_py):
    """The package's .py files plus markerfill/wire.py (one wire decoder for the package and the
    standalone clients/python/markerfill_client.py script)."""

    def run(self):
        super().run()
        target = Path(self.build_lib) / "markerfill" / "wire.py"
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(WIRE_SOURCE, target)


class CMakeBuild(build_ext):
    def build_extension(self, ext):
        if shutil.which("cmake") is None:
            sys.exit("setup.py: cmake not found (scripts/install-deps installs the build tools)")
        build_dir = Path(os.environ.get("MARKERFILL_BUILD_DIR", ROOT / "build-pip")).resolve()
        configure = ["cmake", "-S", str(ROOT), "-B", str(build_dir), "-DCMAKE_BUILD_TYPE=Release",
                     "-DMARKERFILL_BUILD_TESTS=OFF", "-DMARKERFILL_BUILD_BENCHMARKS=OFF",
                     "-DMARKERFILL_BUILD_PYTHON=ON", f"-DMARKERFILL_PYTHON3={sys.executable}"]
        if not (build_dir / "CMakeCache.txt").exists() and shutil.which("ninja"):
            configure += ["-G", "Ninja"]
        env = dict(os.environ)
        if shutil.which("ccache"):
            configure.append("-DCMAKE_CXX_COMPILER_LAUNCHER=ccache")
            env.setdefault("CCACHE_BASEDIR", str(ROOT.parent))
        configure += shlex.split(os.environ.get("CMAKE_ARGS", ""))
        subprocess.run(configure, check=True, env=env, stdout=subprocess.DEVNULL)
        subprocess.run(["cmake", "--build", str(build_dir), "--target", "markerfill_python",
                        "-j", str(os.cpu_count() or 2)], check=True, env=env)
        built = sorted((build_dir / "python" / "markerfill").glob("_core*.so"))
        if not built:
            sys.exit(f"setup.py: the build made no _core extension in {build_dir}/python/markerfill")
        target = Path(self.get_ext_fullpath(ext.name))
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(built[-1], target)


if not (ROOT / "CMakeLists.txt").exists() or not WIRE_SOURCE.exists():
    sys.exit("setup.py: build from a markerfill source tree (pip install ./python in a clone)")

setup(
    version=project_version(),
    ext_modules=[Extension("markerfill._core", sources=[])],
    cmdclass={"build_py": BuildPy, "build_ext": CMakeBuild},
)
