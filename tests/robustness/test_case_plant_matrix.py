"""Every built-in case on every built-in plant (read from configs/, so a new one is covered): it runs, or it is
refused before any work in one line with exit 2."""

import json
from pathlib import Path

import pytest
from support import SMALL, cli, compose

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
CASES = sorted(p.stem for p in (CONFIGS / "case").glob("*.yaml"))
PLANTS = sorted(p.stem for p in (CONFIGS / "plant").glob("*.yaml"))
#: the shared offline stage (tests/conftest.py) a plant's Case 3 starts from; another plant trains SMALL itself
STAGES = {"buck": "small", "tank": "tank_small"}
#: the pairs that cannot work: Case 1 feeds back the buck converter's [i_L, v_C]; the oracle inverts its equations
REFUSED = {("case1", "tank"): "TSFuzzyIntegral feeds back the plant state ('i_L', 'v_C')",
           ("oracle", "tank"): "case=oracle needs the buck converter plant"}  # fmt: skip
#: reporting samples a run is long (a brief run: the pairing is under test, not the tracking)
SAMPLES = 20


def plant_preset(plant: str) -> list[str]:
    """The plant with its preset (scenario and grids) where an experiment is named after it."""
    return [f"experiment={plant}"] if (CONFIGS / "experiment" / f"{plant}.yaml").is_file() else [f"plant={plant}"]


def test_the_matrix_is_read_from_the_configs():
    assert {"case1", "case3", "pi", "oracle"} <= set(CASES) and {"buck", "tank"} <= set(PLANTS)


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("case", CASES)
def test_a_case_on_a_plant_runs_or_is_refused_in_one_line(tmp_path, stages, case, plant):
    if plant in STAGES:
        stage = [*stages.overrides(STAGES[plant]), f"plant={plant}"]
        if case.startswith("case3"):
            stages.run(STAGES[plant])
    else:
        stage = [*SMALL, *plant_preset(plant), f"offline.cache_dir={tmp_path / 'cache'}"]
    report_dt = compose("run_online", *stage).scenario.report_dt
    run = tmp_path / "run"
    p = cli("run-online", *stage, f"case={case}", f"duration={SAMPLES * report_dt}", "online.backend=python",
            "log.tensorboard=false", "log.figures=false", f"hydra.run.dir={run}", cwd=tmp_path)  # fmt: skip
    out = p.stdout + p.stderr
    assert "Traceback" not in out, out
    if p.returncode == 2 or (case, plant) in REFUSED:
        assert p.returncode == 2, out
        errors = [ln for ln in out.splitlines() if "ERROR" in ln or ln.startswith("error:")]
        assert len(errors) == 1, out
        assert REFUSED.get((case, plant), "") in errors[0]
        assert not (run / "metrics.json").exists()  # refused before any work
        assert (case, plant) in REFUSED or plant not in STAGES, f"{case} on {plant} refused: {errors[0]}"
    else:
        assert p.returncode == 0, out
        m = json.loads((run / "metrics.json").read_text())
        assert m["plant"] == plant and m["n_steps"] >= 1 and not m["plant_failed"]
        assert m["n_steps"] == SAMPLES or m["diverged"], m["stop_reason"]
