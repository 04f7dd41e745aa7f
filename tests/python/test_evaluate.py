"""markerfill.evaluate gives the records of `markerfill evaluate --json`."""

import json
import math

import pytest

import markerfill

ARGS = {"gaps": "12,0.5s", "markers": "1,3", "repeats": 3, "seed": 7, "methods": "spline,ours"}


def test_evaluate_equals_cli_json(cli, tmp_path, data_dir):
    path = data_dir / "c3dorg-sample01_Eb015pr.c3d"
    out = tmp_path / "report.json"
    done = cli("evaluate", path, "--gaps", ARGS["gaps"], "--markers", ARGS["markers"],
               "--repeats", ARGS["repeats"], "--seed", ARGS["seed"], "--methods",
               ARGS["methods"], "--json", out, "--no-timing", "-q")
    assert done.returncode == 0, done.stderr
    expected = json.loads(out.read_text())

    records = markerfill.evaluate(path, **ARGS)
    assert len(records) == 2 * 2 * 2
    by_key = {(r["gap"], r["markers"], r["method"]): r for r in records}
    for condition in expected["conditions"]:
        for method, summary in condition["results"].items():
            record = by_key[(condition["gap"], condition["markers"], method)]
            assert record["gaps"] == condition["gaps"]
            assert record["samples"] == summary["samples"] > 0
            for key in ("mean_mm", "rmse_mm", "p95_mm", "max_mm", "within_1sd", "within_2sd"):
                if summary[key] is None:
                    assert record[key] is None, key
                else:  # the JSON holds 9 significant digits
                    assert math.isclose(record[key], summary[key], rel_tol=1e-8), key
    assert by_key[("12", "1", "spline")]["within_1sd"] is None  # spline reports no sd
    assert by_key[("12", "1", "ours")]["within_1sd"] is not None


def test_evaluate_accepts_trials_and_rejects_bad_lists(data_dir):
    trial = markerfill.read(data_dir / "c3dorg-sample01_Eb015pr.c3d")
    records = markerfill.evaluate(trial, gaps="12", markers="1", repeats=2, methods="linear")
    assert [r["method"] for r in records] == ["linear"]
    assert "ours" in markerfill.evaluation_methods()
    with pytest.raises(markerfill.Error, match="magic"):
        markerfill.evaluate(trial, methods="magic")
