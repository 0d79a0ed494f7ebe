"""Identification that holds on unseen records: the free-run stability check (`offline.stability`), selection
by blocked cross-validation (`offline.crossval`), divergence and extrapolation reported by validate-model."""

import json
import logging
import warnings

import numpy as np
import pytest
import torch

from narmax_ctrl import assess, checkpoint, data, validation
from narmax_ctrl.config import ColumnsCfg, DataCfg, OfflineCfg, PolyCfg, StabilityCfg, ValidateModelConfig
from narmax_ctrl.models import PolyNarx
from narmax_ctrl.models.polynomial import term_index
from narmax_ctrl.offline import crossval, stability
from narmax_ctrl.offline.identification import split_parts
from narmax_ctrl.offline.outputs import PLANT_MODEL


def first_order(n: int, rng: np.random.Generator, noise: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """y_k = 0.6 y_{k-1} + 0.5 u_{k-1} + 0.1 u_{k-1}^2 + e_k under held random levels of u in [0, 1]."""
    u = np.repeat(rng.uniform(0, 1, n // 10 + 1), 10)[:n]
    y = np.zeros(n)
    for k in range(1, n):
        y[k] = 0.6 * y[k - 1] + 0.5 * u[k - 1] + 0.1 * u[k - 1] ** 2 + noise * rng.standard_normal()
    return u, y


def probes_of(u, y, m=1):
    k = np.arange(m, len(u))
    return stability.Probes.of(u, y, k, m, StabilityCfg())


def test_a_model_with_an_unstable_pole_is_caught_and_a_stable_one_passes():
    """y_k = a y_{k-1} + u_k: |a| > 1 leaves the bound on the record itself, |a| < 1 stays on every probe."""
    u, y = first_order(300, np.random.default_rng(0))
    index = term_index([[1], [0]], 2)  # y(k-1), u(k) over the regressors [u(k), y(k-1)]
    bound = stability.Bound.of(y, 2.0)
    thetas = np.array([[1.3, 1.0], [0.6, 0.5]])
    hits = stability.first_exits(thetas, index, probes_of(u, y), (0,), (1,), 1.0, 1.0, bound)
    assert hits[1] is None
    assert hits[0] is not None and hits[0]["probe"] == "record"
    assert not bound.lo <= hits[0]["value"] <= bound.hi
    # 1.3^k grows from the start: it leaves a bound of a few units within some tens of samples
    assert hits[0]["sample"] < 60


def test_a_model_stable_on_the_record_but_not_on_a_step_of_its_range_is_caught():
    """y_k = 0.5 y_{k-1} + 0.2 u_k + 0.9 y_{k-1}^2 u_k: on the record u is 0 but for one sample, and y decays
    back to 0; held at u = 1 (the top of the record's range, which the `steps` probes hold) it has no fixed
    point (0.9 y^2 - 0.5 y + 0.2 > 0) and grows without bound."""
    n = 200
    u = np.zeros(n)
    u[100] = 1.0
    y = np.zeros(n)
    for k in range(1, n):
        y[k] = 0.5 * y[k - 1] + 0.2 * u[k] + 0.9 * y[k - 1] ** 2 * u[k]
    index = term_index([[1], [0], [0, 1, 1]], 2)
    theta = np.array([[0.5, 0.2, 0.9]])
    hits = stability.first_exits(theta, index, probes_of(u, y), (0,), (1,), 1.0, 1.0, stability.Bound.of(y, 2.0))
    assert hits[0] is not None and hits[0]["probe"].startswith("steps")


def test_the_batched_check_finds_the_exits_of_one_run_per_probe():
    """`first_exits` (every model on every probe in one loop) against the check run by run: each model's free
    run on each record window and each synthetic probe simulated alone (`loop_free_run`), the first probe in
    order that leaves the bound. Stable, slowly and fast diverging models; a record of two windows."""
    from test_polynomial import loop_free_run

    u, y = first_order(600, np.random.default_rng(2))
    m, u_lags, y_lags = 2, (0, 1), (1, 2)
    k = np.r_[np.arange(m, 250), np.arange(300, 600)]  # a break: two record windows
    probes = stability.Probes.of(u, y, k, m, StabilityCfg())
    assert len(probes.windows) == 2 and len(probes.names) == 9
    index = term_index([[2], [3], [0], [1], [0, 2], [2, 2], []], 4)
    stable = [0.6, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0]
    # stable; diverging on the record, slowly and fast; stable on the record, not held at the top of its range
    thetas = np.array([stable, [1.02, 0, 0.5, 0, 0, 0, 0], [0.6, 0, 0.5, 0, 0.9, 0.3, 0], [1.5, 0, 0.5, 0, 0, 0, 0.1],
                       [0.6, 0, 0.5, 0, 0, 0.1, 0], [0.5, 0.2, 0.4, 0.1, -0.6, 0.05, 0.02]])  # fmt: skip
    S_u, S_y, bound = 1.0, 1.0, stability.Bound.of(y, 2.0)
    got = stability.first_exits(thetas, index, probes, u_lags, y_lags, S_u, S_y, bound)
    limit = 10 * max(abs(bound.lo), abs(bound.hi))
    a0 = probes.windows[0][0]
    runs = [("record", a, u[a:b], y[a : a + m], 1e3 * (np.abs(y[a : a + m]).max() + 1)) for a, b in probes.windows]
    runs += [(name, 0, probes.U[p], y[a0 : a0 + m], limit) for p, name in enumerate(probes.names)]
    want = []
    for theta in thetas:
        hit = None
        for name, start, up, y0, lim in runs:
            with np.errstate(all="ignore"):
                e = bound.first_exit(loop_free_run(theta, index, up, y0, u_lags, y_lags, S_u, S_y, lim))
            if e is not None:
                hit = {"probe": name, "sample": start + m + e[0], "value": e[1]}
                break
        want.append(hit)
    assert got == want
    assert got[0] is None and [h["probe"] for h in got[1:5]] == ["record"] * 3 + ["steps of 20 1"]


def test_bound_first_exit():
    b = stability.Bound.of(np.array([0.0, 1.0, 2.0]), 0.5)
    assert (b.lo, b.hi) == (0.0, 2.0)
    assert b.first_exit(np.array([0.5, 1.9, 2.1, 5.0])) == (2, 2.1)
    assert b.first_exit(np.array([0.5, np.nan]))[0] == 1
    assert b.first_exit(np.array([0.5, 1.5])) is None


def cv_select(u, y, cfg):
    lags = data.Lags(tuple(range(cfg.max_u_lag + 1)), tuple(range(1, cfg.max_y_lag + 1)))
    X, Y, k = data.regressors(u, y, lags, 1.0, 1.0)
    return crossval.select(X, Y, k, split_parts(len(k), [0.6, 0.2, 0.2]), u, y, lags, cfg, 1.0, 1.0)


def test_the_cross_validated_choice_is_reproducible_and_finds_the_systems_terms():
    u, y = first_order(600, np.random.default_rng(1))
    cfg = PolyCfg(max_u_lag=2, max_y_lag=2, max_terms=8, noise_lags=[1, 2], selection="cv", max_zero=None)
    _, r1, c1 = cv_select(u, y, cfg)
    _, r2, c2 = cv_select(u, y, cfg)
    assert r1["terms"] == r2["terms"] and c1 == c2 and r1["cv"] == r2["cv"]
    assert {"y(k-1)", "u(k-1)"} <= set(r1["terms"])
    assert r1["cv"]["folds"] == cfg.cv_folds * cfg.cv_repeats
    assert r1["stability"]["rejected"] == [] and r1["stability"]["bound"][0] < y.min()


def test_the_one_standard_error_rule_prefers_the_simpler_candidate_within_the_spread():
    cands = [crossval.Candidate(1, 2, ()), crossval.Candidate(2, 9, (1,))]
    spread = np.array([-0.1, -0.05, 0.0, 0.05, 0.1])  # the best's standard error: 0.079 / sqrt(5) = 0.035
    close = np.column_stack([0.30 + spread + 0.01, 0.30 + spread])  # the simple one within the spread
    assert crossval.ranking(cands, close, 1.0, 5)[0][0] == 0
    far = np.column_stack([0.60 + spread, 0.30 + spread])  # the simple one far worse
    assert crossval.ranking(cands, far, 1.0, 5)[0][0] == 1
    diverges = far.copy()
    diverges[2, 1] = np.inf  # a candidate that diverges on one fold is never chosen
    assert crossval.ranking(cands, diverges, 1.0, 5)[0] == [0]


def test_fold_rows_hold_out_each_block_once_and_keep_its_lags_out_of_training():
    k = np.arange(3, 103)
    folds = crossval.fold_rows(k, 5, 3)
    held = np.concatenate([h for _, h in folds])
    assert sorted(held) == list(range(100))
    for train, h in folds:
        assert not set(train) & set(h)
        for j in range(4):  # no training row's regressors reach into the held-out samples
            assert not set(k[train] - j) & set(k[h])


@pytest.fixture
def diverging_model(tmp_path):
    """A train-offline folder holding y_k = 1.2 y_{k-1} + 0.1 u_k, identified (as recorded) on y in [0, 1]."""
    model = PolyNarx([0], [1], [[1], [0]])
    model.theta.data[:] = torch.tensor([1.2, 0.1], dtype=torch.float64)
    folder = tmp_path / "off"
    folder.mkdir()
    metrics = {"identification_range": validation.record_range(np.array([0.0, 1.0]), np.array([0.0, 1.0]))}
    checkpoint.save(folder / f"{PLANT_MODEL}.pt", PLANT_MODEL, model, model.structure(), {}, "", metrics)
    return folder


def test_validate_model_reports_where_the_free_run_diverges_in_one_line(diverging_model, tmp_path, caplog):
    n = 3000  # long enough for 1.2^k to overflow a float64
    rng = np.random.default_rng(0)
    u, y = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
    csv = tmp_path / "rec.csv"
    np.savetxt(csv, np.column_stack([np.arange(n) * 1e-3, u, 2 * y]), delimiter=",", header="t,u,y", comments="")
    record = OfflineCfg(data=DataCfg(path=str(csv), columns=ColumnsCfg()))
    cfg = ValidateModelConfig(offline_dir=str(diverging_model), offline=record)
    out = tmp_path / "val"
    out.mkdir()
    with warnings.catch_warnings(), caplog.at_level(logging.WARNING):
        warnings.simplefilter("error")  # no raw numpy warning reaches the user
        report = assess.validate_model(cfg, out)
    lines = [r.getMessage() for r in caplog.records if "left the bound" in r.getMessage()]
    assert len(lines) == 1
    at = report["free_run_diverged_at"]
    # the bound: the middle of [0, 1] +/- 2 ranges; 1.2^k from y(0) <= 2 passes 2.5 within 40 samples
    assert at["bound"] == pytest.approx([-1.5, 2.5])
    assert 0 <= at["sample"] < 40 and at["value"] > at["bound"][1]
    assert f"sample {at['sample']}" in lines[0]
    saved = json.loads((out / "validation.json").read_text())
    assert saved["free_run_diverged_at"]["sample"] == at["sample"]
    # the record's output (0..2) leaves the identification range (0..1): one extrapolation line
    extra = [r.getMessage() for r in caplog.records if "extrapolates" in r.getMessage()]
    assert len(extra) == 1 and saved["extrapolation"]["y"] == pytest.approx(np.mean(2 * y[1:] > 1.0))


def test_extrapolation_counts_the_samples_outside_amplitude_and_rate():
    seen = validation.record_range(np.array([0.0, 0.5, 1.0]), np.array([0.0, 1.0, 2.0]))
    frac = validation.extrapolation(np.array([0.0, 1.5, 1.0, 0.0]), np.array([0.0, 1.0, 2.0, 2.0]), seen)
    assert frac == {"u": 0.25, "y": 0.0, "du": pytest.approx(2 / 3), "dy": 0.0}


def test_the_validate_model_command_says_diverged_and_exits_0(diverging_model, tmp_path):
    """The console command on a record where the model diverges: exit 0 (a report), one line saying where, no
    NaN figure and no raw numpy warning in what the user reads."""
    from support import cli

    n = 3000
    rng = np.random.default_rng(1)
    csv = tmp_path / "rec.csv"
    np.savetxt(csv, np.column_stack([np.arange(n) * 1e-3, rng.uniform(0, 1, n), rng.uniform(0, 1, n)]),
               delimiter=",", header="t,u,y", comments="")  # fmt: skip
    p = cli("validate-model", f"offline_dir={diverging_model}", f"offline.data.path={csv}", cwd=tmp_path)
    text = p.stdout + p.stderr
    assert p.returncode == 0, text
    assert "free run diverged (left [-1.5, 2.5] at sample" in text
    assert "RuntimeWarning" not in text and "nan" not in text.lower() and "Logging error" not in text
