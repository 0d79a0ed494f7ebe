"""The polynomial NARMAX plant model through the commands: identified on the nominal plant to the
issue's accuracy, then used by a Case 3 run (cached stage) and exported to C."""

import json

import pytest
from support import cli

pytestmark = pytest.mark.slow

NOMINAL = ["plant.uncertainty=false", "plant.delay=false", "offline.model.kind=polynomial"]
SMALL_CTRL = ["offline.controller.rlo.particles=6", "offline.controller.rlo.iterations=3",
              "offline.controller.rlo.final_epochs=100", "offline.controller.retries=0"]  # fmt: skip


def test_polynomial_stage_identifies_runs_online_and_exports(tmp_path):
    cache = f"offline.cache_dir={tmp_path / 'cache'}"
    p = cli("train-offline", *NOMINAL, *SMALL_CTRL, cache, f"hydra.run.dir={tmp_path / 'off'}", "log.progress=false",
            cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    m = json.loads((tmp_path / "off" / "metrics.json").read_text())
    # nominal plant: free run within 1e-3 of std y (seed 0 measured 6e-4), far below the ARX on the same lags
    assert m["free_run_nrmse"] < 1e-3 < m["arx"]["free_run_nrmse"] / 10
    sel = m["model_selection"]
    assert 0 in sel["u_lags"] and len(sel["terms"]) == sel["n_terms"]
    assert any("*" in t for t in sel["terms"])  # the bilinear u i_L term needs products
    assert sel["max_zero"] == 0.7 and 0 < sel["input_zero_max"] < 0.7  # a controller is trained on it: invertible

    run = tmp_path / "run"
    p = cli("run-online", *NOMINAL, *SMALL_CTRL, cache, "duration=0.05", f"hydra.run.dir={run}", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "reusing" in p.stdout + p.stderr  # the stage train-offline cached
    r = json.loads((run / "metrics.json").read_text())
    assert r["n_steps"] == 500 and 0 < r["sum_abs_e"] < 1e3

    out = tmp_path / "c"
    p = cli("export-c", *NOMINAL, *SMALL_CTRL, cache, f"export.out_dir={out}", "export.allow_unaccepted=true",
            f"hydra.run.dir={tmp_path / 'exp'}", cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    weights = (out / "narmax_ctrl_weights.h").read_text()
    assert "TERMS[NC_NP][NC_ND]" in weights and "#define NC_POLY 1" in (out / "narmax_ctrl_config.h").read_text()
