"""`compare` reads each run's metrics as untrusted: a malformed one is skipped with its path, an infinite or NaN
error is a diverged run, and no invalid run ranks above a valid one."""

import csv
import json

import numpy as np
import pytest

from narmax_ctrl import report


def fake_run(folder, metrics_text):
    """A finished run whose metrics.json is `metrics_text` as written (JSON with Infinity/NaN allowed)."""
    folder.mkdir(parents=True)
    (folder / "metrics.json").write_text(metrics_text)
    t = np.arange(1, 101) * 1e-4
    np.savez(folder / "trajectory.npz", t=t, r=np.ones_like(t), y=np.full_like(t, 0.9), u=np.zeros_like(t))
    return folder


def metrics(**fields):
    """metrics.json text of a pi run with `fields` (a value given as str is written verbatim: Infinity, NaN)."""
    m = {"case": "pi", "Ts": 1e-4, "duration_s": 0.01, "sum_abs_e": 1.5, "diverged": False}
    raw = {k: v for k, v in fields.items() if isinstance(v, str) and v in ("Infinity", "-Infinity", "NaN")}
    text = json.dumps(m | {k: v for k, v in fields.items() if k not in raw})
    for k, v in raw.items():
        text = text[:-1] + f', "{k}": {v}}}'
    return text


def ranked(tmp_path, caplog, bad_text):
    """compare over a good run (sum 1.5) and `bad`: its rows in rank order, as comparison.csv has them."""
    fake_run(tmp_path / "runs" / "good", metrics())
    fake_run(tmp_path / "runs" / "bad", bad_text)
    assert report.main([str(tmp_path / "runs"), "--out", str(tmp_path / "cmp")]) == 0
    with open(tmp_path / "cmp" / "comparison.csv") as f:
        return list(csv.DictReader(f))


# a run whose sum is not a sum: skipped, with the folder named (it was ranked first or shown as a result)
MALFORMED = [
    ({"sum_abs_e": -3.0}, "sum_abs_e is -3.0; it cannot be negative"),
    ({"sum_abs_e": -1e-12}, "sum_abs_e is -1e-12; it cannot be negative"),
    ({"sum_abs_e": "-Infinity"}, "sum_abs_e is -inf; it cannot be negative"),
    ({"rms_e": -0.5}, "rms_e is -0.5; it cannot be negative"),
    ({"u_saturated_fraction": -0.1}, "u_saturated_fraction is -0.1; it cannot be negative"),
    ({"duration_s": -1}, "duration_s is -1; it cannot be negative"),
    ({"diverged": "no"}, "diverged is 'no', not true or false"),
    ({"diverged": 0}, "diverged is 0, not true or false"),
    ({"sum_abs_e": [1.0]}, "sum_abs_e is [1.0], not a number"),
]


@pytest.mark.parametrize("fields,message", MALFORMED)
def test_a_malformed_run_is_listed_as_unreadable(tmp_path, caplog, fields, message):
    rows = ranked(tmp_path, caplog, metrics(**fields))
    assert [r["run"] for r in rows] == ["pi Ts=0.0001"]  # the good run alone
    bad = tmp_path / "runs" / "bad"
    assert f"skipping {bad}: unreadable run (" in caplog.text and message in caplog.text


# a run whose error is not finite diverged: it ranks after the good run and shows as diverged, without a sum
NOT_FINITE = [
    {"sum_abs_e": "Infinity"},
    {"sum_abs_e": "NaN"},
    {"rms_e": "Infinity"},  # an infinite RMS cannot come with a finite sum of a finished run
    {"max_abs_e_after_first_period": "NaN", "sum_abs_e": 0.1},
    {"sum_abs_e": 0.01, "diverged": True},  # a partial sum of a diverged run never ranks it first
    {"sum_abs_e": None, "diverged": False},  # no sum, nothing to rank by
]


@pytest.mark.parametrize("fields", NOT_FINITE)
def test_a_run_with_no_finite_error_ranks_last(tmp_path, caplog, fields):
    rows = ranked(tmp_path, caplog, metrics(**fields))
    assert len(rows) == 2, caplog.text
    good, bad = rows
    assert (good["rank"], good["sum_abs_e"], good["diverged"]) == ("1", "1.5", "False")
    assert bad["rank"] == "2" and bad["sum_abs_e"] == ""
    if fields.get("diverged") is not False:
        assert bad["diverged"] == "True"


def test_zero_error_is_a_valid_run_and_ranks_first(tmp_path, caplog):
    rows = ranked(tmp_path, caplog, metrics(sum_abs_e=0.0, case="oracle"))
    assert [(r["case"], r["sum_abs_e"]) for r in rows] == [("oracle", "0.0"), ("pi", "1.5")]
