"""Identification under sensor noise, through the CLI: `train-offline` on the nominal buck converter with
0.02 V of measurement noise on its output, estimated by output error (`model.poly.output_error=true`)."""

import json

import pytest
from support import cli


@pytest.mark.study
def test_output_error_on_a_noisy_plant_passes_the_residual_tests_within_max_zero(tmp_path):
    """With `model.poly.output_error=true` on a plant with measurement noise the model is refined by its
    free-run error, within the controller's bound, and its free-run residuals on the
    test part pass all five correlation tests (seed 0; 7 of 10 seeds pass, docs/identification.md)."""
    run = tmp_path / "noisy"
    p = cli("train-offline", "plant.uncertainty=false", "plant.delay=false", "plant.noise_std=0.02", "seed=0",
            "offline.model.poly.output_error=true",
            f"hydra.run.dir={run}", f"offline.cache_dir={tmp_path / 'cache'}", "log.progress=false",
            cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    sel = json.loads((run / "metrics.json").read_text())["model_selection"]
    assert sel["output_error"] and sel["noise_lags"] == []
    assert sel["input_zero_max"] < sel["max_zero"] == 0.7
    v = json.loads((run / "validation.json").read_text())
    assert v["residuals"] == "free_run"
    failed = {name: t["n_outside"] for name, t in v["correlation"]["tests"].items() if not t["passed"]}
    assert v["correlation"]["passed"], failed
    assert v["free_run_nrmse"] < 0.003  # the noise alone is 0.0026 of the output's spread here
