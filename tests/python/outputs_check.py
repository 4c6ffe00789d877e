"""A finished run's and sweep's outputs, read by the field's own tools: TensorBoard's event files
through tbparse (every scalar of every train.csv and val.csv, and the evaluation's success rate),
and a sweep report's results.csv through pandas, row by row against summary.json.

tests/run.rs and tests/sweep.rs make the run and the sweep, then run one test of this file each,
with IDX_RUN_DIR or IDX_SWEEP_DIR naming the directory. Its name keeps `pytest tests/python` from
collecting it, as it has no outputs to read there."""

import json
import os
import pathlib

import numpy as np
import pandas as pd
import pytest


def test_tensorboard_reads_back_every_scalar_of_the_csv_logs():
    from tbparse import SummaryReader

    run = pathlib.Path(os.environ["IDX_RUN_DIR"])
    dirs = sorted({p.parent for p in run.rglob("train.csv")})
    assert dirs, "no train.csv under the run"
    checked = 0
    for d in dirs:
        events = list(d.glob("events.out.tfevents.*"))
        assert len(events) == 1, f"{d}: {events}"
        scalars = SummaryReader(str(d)).scalars
        got = {(t, int(s)): v for t, s, v in zip(scalars.tag, scalars.step, scalars.value)}
        assert len(got) == len(scalars), f"{d}: a (tag, step) appears twice"
        for log in ["train", "val"]:
            csv = pd.read_csv(d / f"{log}.csv")
            assert len(csv) > 0, f"{d}/{log}.csv"
            for column in csv.columns.drop("step"):
                for step, value in zip(csv.step, csv[column]):
                    tag = f"{log}/{column}"
                    assert (tag, step) in got, f"{d}: no {tag} at step {step}"
                    assert np.float32(value) == pytest.approx(got[tag, step], rel=1e-6, abs=1e-30)
                    checked += 1
        evaluation = d / "eval.json"
        if evaluation.exists():
            result = json.loads(evaluation.read_text())
            rate = result["successes"] / result["episodes"]
            rates = [v for (t, _), v in got.items() if t == "eval/success_rate"]
            assert rates == [pytest.approx(rate)], f"{d}: {rates} against {rate}"
    assert checked > 100, checked


def test_results_csv_matches_every_runs_summary():
    sweep = pathlib.Path(os.environ["IDX_SWEEP_DIR"])
    results = pd.read_csv(sweep / "report" / "results.csv")
    for column in ["run", "representation", "seed_index", "successes", "episodes", "success_rate"]:
        assert column in results.columns, column
    runs = sorted(p.parent for p in sweep.glob("runs/*/summary.json"))
    assert runs, "no finished run"
    expected = 0
    for run in runs:
        for row in json.loads((run / "summary.json").read_text()):
            for seed in row["seeds"]:
                match = results[
                    (results.run == run.name)
                    & (results.representation == row["representation"])
                    & (results.seed_index == seed["seed_index"])
                ]
                assert len(match) == 1, (run.name, row["representation"], seed["seed_index"])
                got = match.iloc[0]
                assert got.successes == seed["successes"] and got.episodes == seed["episodes"]
                assert got.success_rate == pytest.approx(seed["successes"] / seed["episodes"])
                expected += 1
    assert len(results) == expected
