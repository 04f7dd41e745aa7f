"""Wall time of markerfill.read + fill against the `markerfill fill` process (read, fill, write
CSV) on the same file, medians of 5 runs interleaved in one run (not collected by pytest).

    PYTHONPATH=build/python python3 tests/python/bench_fill_vs_cli.py [build/clients/markerfill]
"""
import os
import statistics
import subprocess
import sys
import tempfile
import time

import markerfill

binary = sys.argv[1] if len(sys.argv) > 1 else "build/clients/markerfill"
path = "tests/data/ktk_derrick_tennis-serve-nan.c3d"
out = os.path.join(tempfile.mkdtemp(), "out.csv")
cli, py = [], []
for _ in range(5):
    start = time.perf_counter()
    subprocess.run([binary, "fill", path, out, "-q"], check=True)
    cli.append(time.perf_counter() - start)
    start = time.perf_counter()
    markerfill.fill(markerfill.read(path))
    py.append(time.perf_counter() - start)
c, p = statistics.median(cli), statistics.median(py)
print(f"median of 5: markerfill fill (process, read+fill+write CSV) {c:.3f} s; "
      f"markerfill.read+fill {p:.3f} s; ratio {p / c:.2f}")
