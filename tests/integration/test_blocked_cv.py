"""scripts/blocked_cv.py on the shipped record: every block is a test part once, each fold a full offline stage."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from narmax_ctrl.validation import blocked_folds

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "blocked_cv.py"


@pytest.mark.study  # a minute: the cross-validated selection five times over
def test_blocked_cv_scores_every_block_of_the_shipped_record(tmp_path):
    out = tmp_path / "cv"
    p = subprocess.run([sys.executable, str(SCRIPT), "--folds", "3", "--offsets", "0", "40", "--out", str(out),
                        "experiment=buck_measured"], capture_output=True, text=True, cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    cv = json.loads((out / "cv.json").read_text())
    tests = [(r["offset"], r["test"]) for r in cv["results"]]
    expect = [(o, [f["test"].start + o, f["test"].stop + o]) for o in (0, 40) for f in blocked_folds(1001 - o, 3)]
    assert tests == expect
    for r in cv["results"]:
        folder = out / f"offset_{r['offset']}" / f"fold_{r['fold']}"
        v = json.loads((folder / "validation.json").read_text())
        assert v["free_run_nrmse"] == pytest.approx(r["free_run_nrmse"]) and 0 < r["free_run_nrmse"] < 2
        assert v["n_samples"] == r["test"][1] - r["test"][0] - 8  # the test block less the largest candidate lag
    assert "model: median" in p.stdout and "| offset | fold |" in p.stdout
    assert (out / "cv.png").stat().st_size > 5000


def test_blocked_cv_refuses_a_bad_fold_count_in_one_line(tmp_path):
    p = subprocess.run([sys.executable, str(SCRIPT), "--folds", "2", "--out", str(tmp_path / "cv")],
                       capture_output=True, text=True, cwd=tmp_path)  # fmt: skip
    assert p.returncode != 0 and "Traceback" not in p.stderr
    assert p.stderr.strip().splitlines() == ["blocked_cv: folds must be an integer >= 3 (train, validation and test "
                                             "blocks; got 2)"]  # fmt: skip
