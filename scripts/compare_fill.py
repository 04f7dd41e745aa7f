#!/usr/bin/env python3
"""Mean fill error of a recorded markerfill CSV (with <label>_state columns) against a complete
ground-truth TRC. Standard library only. Usage: compare_fill.py TRUTH.trc RECORDED.csv"""
import csv
import math
import sys

MM_PER = {"mm": 1.0, "cm": 10.0, "m": 1000.0}


def read_trc(path):
    with open(path, newline="") as f:
        lines = f.read().splitlines()
    keys = [k.strip() for k in lines[1].split("\t")]
    values = [v.strip() for v in lines[2].split("\t")]
    units = dict(zip(keys, values)).get("Units", "mm")
    labels = [l.strip() for l in lines[3].split("\t")[2::3] if l.strip()]
    rows = []
    for line in lines[5:]:
        if not line.strip():
            continue
        fields = line.split("\t")[2:]
        rows.append([float(x) * MM_PER[units] if x.strip() else math.nan for x in fields])
    return labels, rows


def main():
    labels, truth = read_trc(sys.argv[1])
    with open(sys.argv[2], newline="") as f:
        # "# units: U" comment lines before the header are not rows.
        reader = csv.DictReader(line for line in f if not line.startswith("#"))
        recorded = list(reader)
    errors = []
    for i, row in enumerate(recorded):
        for k, label in enumerate(labels):
            if row.get(f"{label}_state") != "filled":
                continue
            est = [float(row[f"{label}_{a}"]) for a in "xyz"]
            ref = truth[i][3 * k : 3 * k + 3]
            errors.append(math.dist(est, ref))
    print(f"frames in: {len(truth)}  smoothed frames out: {len(recorded)}")
    if errors:
        errors.sort()
        mean = sum(errors) / len(errors)
        p95 = errors[min(len(errors) - 1, int(0.95 * len(errors)))]
        print(f"filled samples: {len(errors)}  mean error {mean:.2f} mm  p95 {p95:.2f} mm")
    else:
        print("filled samples: 0")


if __name__ == "__main__":
    main()
