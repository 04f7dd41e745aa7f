"""Reads a C3D, fills its gaps and plots the marker with the most filled samples.

    PYTHONPATH=build/python python3 python/examples/fill_and_plot.py [INPUT.c3d] [OUT.png]
"""
import sys

import matplotlib
matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt
import numpy as np

import markerfill

path = sys.argv[1] if len(sys.argv) > 1 else "tests/data/ktk_derrick_tennis-serve-nan.c3d"
png = sys.argv[2] if len(sys.argv) > 2 else "docs/python_example.png"

trial = markerfill.read(path)            # positions: (frames, markers, 3) in trial.units
result = markerfill.fill(trial)          # exactly `markerfill fill` (offline)
filled = result.states == markerfill.State.FILLED
m = int(filled.sum(axis=0).argmax())     # the marker with the most filled samples
print(f"{trial.frame_count} frames, {trial.marker_count} markers, {trial.rate:g} Hz, "
      f"unit {trial.units}; rank {result.report['rank']}, "
      f"{int(filled.sum())} samples filled; plotting {trial.labels[m]} "
      f"({int(filled[:, m].sum())} filled, max 1-sigma {np.nanmax(result.sd[:, m]):.4f} {trial.units})")

t = np.arange(trial.frame_count) / trial.rate
fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 4.5), sharex=True,
                                  gridspec_kw={"height_ratios": [3, 1]})
top.plot(t, result.positions[:, m, 2], color="tab:orange", label="filled")
top.plot(t, trial.positions[:, m, 2], color="tab:blue", label="measured")
top.set_ylabel(f"{trial.labels[m]} z ({trial.units})"); top.legend()
bottom.plot(t, result.sd[:, m], color="tab:orange")
bottom.set_ylabel(f"1σ ({trial.units})"); bottom.set_xlabel("time (s)")
fig.tight_layout(); fig.savefig(png, dpi=120)
print(f"wrote {png}")
