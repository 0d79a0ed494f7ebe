"""The model that carries the plant's echo through train-offline, validate-model and run-online, on the full
buck converter: estimated from the record (`offline.model.echo=estimate`, the default) or the plant's known schedule
(`offline.model.echo=plant`)."""

import json

import numpy as np
import pytest
from support import cli

from narmax_ctrl.plants import BuckConverter

pytestmark = pytest.mark.slow
Ts = 1e-4


@pytest.fixture(scope="module")
def trained(stages):
    """The default stage (its model carries the echo it estimated, `offline.model.echo=estimate`), as train-offline
    wrote it."""
    off = stages.run("default")
    return off, json.loads((off / "metrics.json").read_text())


def test_train_offline_estimates_the_echo_and_fits_the_full_plant(trained):
    """From the record alone: the plant's schedule `tau(t) = 1e-2 (1 + sin 10t)` within 2 samples RMS over the
    record, `zeta` within 5 % of the plant's 0.1; the model's free run <= 0.03 (black-box: 0.057)."""
    _, m = trained
    echo = m["model"]["echo"]
    assert m["echo_estimate"]["found"] and echo["Ts"] == Ts
    assert echo["zeta"] == pytest.approx(0.1, rel=0.05)
    t = np.arange(20_000) * Ts  # the default excitation's record
    tau = echo["tau0"] + echo["tau1"] * np.sin(echo["omega"] * t + echo.get("phi", 0.0))
    assert np.sqrt(np.mean((tau - 1e-2 * (1 + np.sin(10 * t))) ** 2)) / Ts < 2.0
    assert m["free_run_nrmse"] < 0.03 and m["arx"]["echo"] == echo
    assert m["controller_structure"]["accepted"]


def test_validate_model_applies_the_echo_on_a_fresh_record(trained, tmp_path):
    """A record the stage never saw (another excitation of the same plant, from rest): validate-model's free
    run is as good as the test part's."""
    off, _ = trained
    rng = np.random.default_rng(7)  # random levels held 5-300 periods
    u = np.concatenate([np.full(rng.integers(5, 300), rng.uniform(-0.3, 0.4)) for _ in range(60)])
    sim = BuckConverter(Ts).simulate(u)
    np.savez(tmp_path / "fresh.npz", u=sim.u, y=sim.y)
    run = tmp_path / "val"
    p = cli("validate-model", f"offline_dir={off}", f"offline.data.path={tmp_path / 'fresh.npz'}",
            f"offline.data.Ts={Ts}", f"hydra.run.dir={run}", cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    v = json.loads((run / "validation.json").read_text())
    assert v["free_run_nrmse"] < 0.03
    # the same record sampled at another period: refused in one line, not mis-scored
    p = cli("validate-model", f"offline_dir={off}", f"offline.data.path={tmp_path / 'fresh.npz'}",
            "offline.data.Ts=2e-4", f"hydra.run.dir={run}_2", cwd=tmp_path)  # fmt: skip
    out = p.stdout + p.stderr
    assert p.returncode != 0 and "Traceback" not in out
    assert "sampled at 0.0002 s" in out and "at 0.0001 s: a model predicts at its own period only" in out


def test_run_online_tracks_with_the_echo(trained, tmp_path):
    off, _ = trained
    run = tmp_path / "online"
    p = cli("run-online", f"offline_dir={off}", "duration=0.3", f"hydra.run.dir={run}", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    m = json.loads((run / "metrics.json").read_text())
    assert not m["diverged"] and m["max_abs_e_after_first_period"] < 0.01


def test_a_record_too_short_for_the_echo_is_refused_in_one_line(tmp_path):
    """300 samples: with the known schedule the echo reaches 202 back, none of the training part is left to
    estimate `zeta` on; the estimate finds no echo there, and the one input level of the test part leaves
    nothing to validate on."""
    short = ["train-offline", "offline.excitation.n_samples=300", "offline.data.y_tol_frac=10", "offline.data.u_tol=10",
             f"offline.cache_dir={tmp_path / 'cache'}"]  # fmt: skip
    p = cli(*short, "offline.model.echo=plant", f"hydra.run.dir={tmp_path / 'plant'}", cwd=tmp_path)
    out = p.stdout + p.stderr
    assert p.returncode == 2 and "the delay reaches 202 samples back" in out and "offline.model.echo=off" in out
    assert "Traceback" not in out
    p = cli(*short, f"hydra.run.dir={tmp_path / 'estimate'}", cwd=tmp_path)
    out = p.stdout + p.stderr
    assert p.returncode == 2 and "test part holds one input value" in out and "Traceback" not in out
