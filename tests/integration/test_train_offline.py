"""train-offline end to end on a small configuration, through the console script."""

import json
import math

import pytest
import torch
from support import SMALL, SMALL_NETWORK, TANK_SMALL, cli, compose, scalar_tags

from narmax_ctrl import checkpoint, offline
from narmax_ctrl.models import FuzzyController, NarxPlant


def test_train_offline_cli_writes_checkpoints_metrics_figures(tmp_path):
    """The network stage (`offline.model.kind=network`): its swarm's history, checkpoint and TensorBoard tags too."""
    run_dir = tmp_path / "run"
    p = cli(
        "train-offline",
        *SMALL,
        *SMALL_NETWORK,
        "offline.model.rlo.epochs=1",
        "offline.controller.rlo.epochs=1",
        f"hydra.run.dir={run_dir}",
        f"offline.cache_dir={tmp_path / 'cache'}",
        cwd=tmp_path,
    )
    out = p.stdout + p.stderr
    assert p.returncode == 0, out
    m = json.loads((run_dir / "metrics.json").read_text())
    for key in ("one_step_nrmse", "free_run_nrmse", "sum_abs_emod_test", "controller_fit_rmse", "fit_s",
                "model_pso_history", "controller_structure", "arx"):  # fmt: skip
        assert key in m, key
    assert len(m["model_pso_history"]) == 2 and m["one_step_nrmse"] < 0.2
    assert m["excitation"]["failures"] == []
    tries = m["controller_attempts"]  # every training of the controller, the kept one among them
    # the small budget trains it once (offline.controller.retries=0), and once more by the fallback if that fails
    assert [t["training"] for t in tries] == ["specialized", "direct"][: 1 if tries[0]["accepted"] else 2]
    checks = [{k: v for k, v in t.items() if k not in ("fit_s", "training")} for t in tries]
    assert m["controller_training"] == tries[checks.index(m["controller_structure"])]["training"]
    cache = tmp_path / "cache" / m["config_hash"]
    for folder in (run_dir, cache):
        ck = checkpoint.load(folder / "plant_model.pt", "plant_model", NarxPlant().structure(), m["config_hash"])
        assert ck["version"] and ck["config"]["seed"] == 0
        checkpoint.load(folder / "controller.pt", "controller", config_hash=m["config_hash"])
    for fig in ("model_fit", "controller_fit", "fitness"):
        assert (run_dir / "figures" / f"{fig}.png").stat().st_size > 5000
    tags, _ = scalar_tags(run_dir / "tb")
    assert {"offline/model/loss_train", "offline/model/pso/best_fitness", "offline/controller/pso/std_fitness"} <= tags
    assert str(cache.resolve()) in out  # says where it wrote


def load(*overrides):
    return compose("train_offline", *overrides)


def test_cache_is_found_by_hash_and_depends_on_the_config(tmp_path, stages):
    cfg = load(*SMALL, f"offline.cache_dir={tmp_path}")
    assert offline.load_cached(cfg) is None
    trained = stages.result("small")  # trained by train-offline's path; its cache entry copied here
    stages.cache_copy("small", tmp_path)
    again = offline.load_or_train(cfg, tmp_path / "run2")
    assert again.config_hash == trained.config_hash and not (tmp_path / "run2").exists()
    x = torch.randn(5, len(trained.model.u_lags) + len(trained.model.y_lags))  # the lags the selection kept
    with torch.no_grad():
        assert torch.allclose(again.model(x), trained.model(x).to(again.model(x).dtype))
    assert isinstance(again.controller, FuzzyController)
    assert offline.config_hash(load(*SMALL, f"offline.cache_dir={tmp_path}", "seed=1")) != trained.config_hash
    assert offline.config_hash(load(*SMALL, f"offline.cache_dir={tmp_path / 'elsewhere'}")) == trained.config_hash


@pytest.mark.parametrize(
    "override,message",
    [
        ("offline.model.rlo.rho=1.5", "model.rlo.rho must lie in [0, 1]"),
        ("offline.model.rlo.particles=0", "model.rlo.particles, iterations, epochs must be >= 1"),
        ("offline.controller.M=0", "controller.M must be an integer >= 1 .got 0."),
        ("offline.model.y_lags=[0]", "model.y_lags must be distinct integers >= 1"),
        ("offline.excitation.kind=noise", "unknown excitation kind"),
        ("offline.model.echo=on", "model.echo must be one of .'off', 'plant'."),
        ("offline.model.echo_y_lags=[]", "model.echo_y_lags must be one or more distinct integers >= 1"),
        ("offline.model.echo_u_lags=[0,0]", "model.echo_u_lags must be distinct integers >= 0"),
    ],
)
def test_offline_config_errors_name_the_key(tmp_path, override, message):
    from narmax_ctrl.config import ConfigError

    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        offline.train_configured(load(*SMALL, override, f"offline.cache_dir={tmp_path}"), tmp_path / "run")


def test_plain_aprbs_is_refused_for_missing_input_coverage(tmp_path):
    """A plain APRBS whose output spans the reference covers too little of the input range it needs."""
    from narmax_ctrl.config import ConfigError

    cfg = load(
        "offline.excitation.kind=aprbs",
        "offline.excitation.lo=-0.13",
        "offline.excitation.hi=0.26",
        f"offline.cache_dir={tmp_path}",
    )
    with pytest.raises(ConfigError, match="excitation.lo"):
        offline.train_configured(cfg, tmp_path / "run")


def test_second_plant_goes_through_the_same_pipeline(tmp_path, stages):
    """experiment=tank: train-offline, then run-online Case 3, with no change to training or control code."""
    assert (stages.run("tank_small") / "controller.pt").is_file()  # train-offline's stage, shared
    p = cli("run-online", *stages.overrides("tank_small"), "duration=600", f"hydra.run.dir={tmp_path / 'on'}",
            cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    m = json.loads((tmp_path / "on" / "metrics.json").read_text())
    assert m["plant"] == "tank" and m["report_dt"] == 2.0 and m["n_steps"] == 300 and not m["diverged"]
    assert m["max_abs_e_after_first_period"] < 5.0  # degrees, on a 35-55 degC reference
    assert "reusing" in p.stdout + p.stderr


@pytest.mark.study
def test_ts_analysis_end_to_end(tmp_path):
    """ts-analysis on a small grid and budget: the figure, the JSON, a corner on the grid, the stability limits."""
    run = tmp_path / "ts"
    small = [*SMALL[1:], *SMALL_NETWORK[1:], "offline.model.rlo.epochs=1", "offline.controller.rlo.epochs=1"]
    p = cli("ts-analysis", "ts_grid=[5e-5,1e-4,2e-4,5e-4,1e-3]", *small, f"offline.cache_dir={tmp_path / 'c'}",
            f"hydra.run.dir={run}", cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    res = json.loads((run / "ts_analysis.json").read_text())
    grid = [g["Ts"] for g in res["grid"]]
    assert grid == [5e-5, 1e-4, 2e-4, 5e-4, 1e-3]
    assert res["csp"] in grid and res["ubsp"] in grid and res["ubsp"] >= res["csp"]
    assert res["stability_limit"]["case1"] == pytest.approx(2.5e-5, rel=0.1)
    assert (run / "fig1_ts.png").stat().st_size > 20_000


@pytest.mark.slow
def test_a_failed_controller_is_trained_again_from_other_seeds(tmp_path):
    """The tank's small-budget controller fails its structure check: with retries, the first training is the
    single one, every attempt is recorded under its own seed, and the kept one is the first accepted, or,
    when none is, the nearest to accepted (smallest |log(b0 du/dy)| among the right signs)."""
    common = [*TANK_SMALL, "log.progress=false",
              f"offline.cache_dir={tmp_path / 'cache'}", "offline.controller.fallback=null"]  # fmt: skip
    once = offline.cache.train_configured(load(*common, "offline.controller.retries=0"), tmp_path / "once").metrics
    m = offline.cache.train_configured(load(*common, "offline.controller.retries=2"), tmp_path / "retried").metrics
    assert not once["controller_structure"]["accepted"]
    tries = [{k: v for k, v in t.items() if k not in ("fit_s", "training")} for t in m["controller_attempts"]]
    assert tries[0] == once["controller_structure"] and len({t["seed"] for t in tries}) == len(tries)
    accepted = [t["accepted"] for t in tries]
    if any(accepted):
        assert accepted.index(True) == len(tries) - 1 and m["controller_structure"] == tries[-1]
    else:
        assert len(tries) == 3

        def distance(t):  # S >= 1 ("repeat the last u") first, then the gain ratio's distance from 1
            r = t["inverse_gain_ratio"]
            return t["sum_past_u_sensitivity"] >= 1, abs(math.log(r)) if r > 0 else math.inf

        nearest = min(range(3), key=lambda i: distance(tries[i]))
        assert m["controller_structure"] == tries[nearest]


@pytest.mark.slow
def test_the_fallback_method_trains_only_after_every_training_failed(tmp_path):
    """The tank's small-budget controller fails every specialized training: the direct ones follow, each
    recorded with its method and seed (the same seeds again); the kept controller is the first accepted direct
    one, or, when none passes, the specialized one the same stage keeps without the fallback."""
    common = [*TANK_SMALL, "log.progress=false",
              f"offline.cache_dir={tmp_path / 'cache'}", "offline.controller.retries=1"]  # fmt: skip
    alone = offline.cache.train_configured(
        load(*common, "offline.controller.fallback=null"), tmp_path / "alone"
    ).metrics
    m = offline.cache.train_configured(load(*common), tmp_path / "fallback").metrics
    assert not alone["controller_structure"]["accepted"]
    tries = m["controller_attempts"]
    methods = [t["training"] for t in tries]
    assert methods[:2] == ["specialized"] * 2 and set(methods[2:]) == {"direct"} and len(tries) in (3, 4)
    assert [t["seed"] for t in tries[2:]] == [t["seed"] for t in tries[: len(tries) - 2]]
    direct = [t for t in tries[2:] if t["accepted"]]
    if direct:
        assert m["controller_training"] == "direct" and m["controller_structure"]["seed"] == direct[0]["seed"]
        assert len(tries) == 2 + tries[2:].index(direct[0]) + 1  # stops at the first accepted
    else:
        assert m["controller_training"] == "specialized"
        assert m["controller_structure"] == alone["controller_structure"]
