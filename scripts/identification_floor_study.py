"""What limits identification on the simulated plants? The polynomial model (unconstrained) over seeds.

    python scripts/identification_floor_study.py [--seeds 5] [--json floor.json]    (about 3 minutes)

Free-run NRMSE on the test part of the project's identification records, median over seeds, for:

- `full`, `delay_only` (`plant.uncertainty=false`), `drift_only` (`plant.delay=false`): which of
  the two disturbances of eq. (1b) the model cannot follow;
- `sim_error`: the full plant's chosen coefficients refined by simulation error (trust-region least
  squares on the free run of the training part, scipy's `least_squares`);
- `echo_windows`: the full plant's chosen terms plus the input's averages over `--windows` windows of
  `--width` lags (1 .. windows x width, spanning the delay's 0-200 samples), least squares.
- `known_echo`: grey-box, the echo `zeta v_o(t - tau(t))` taken as known (the plant's `zeta` and delay
  schedule): the polynomial identified on the undelayed output, the echo added back in its free run.

- `residuals`: the correlation tests on the nominal plant's test part when the record has measurement
  noise (`--noise` V), with the moving-average noise terms of `--noise-lags` and any other
  `--residual-overrides` (the number of values outside the band and the largest, per test).
  `--output-error` sets `offline.model.poly.output_error=true` (the chosen coefficients refined by the training
  part's free-run error); the tests then take the free-run residuals, the prediction errors of an
  output-error model, and also run on the record's own noise, for reference.
  `--residual-overrides offline.model.poly.max_zero=0.7` selects within the controller's invertibility bound, as
  `train-offline` does on a simulated plant (here it is unconstrained, as for a measured record).

Longer records need no code: `excitation.n_samples` (see docs/identification.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import statistics

import numpy as np
import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

import narmax_ctrl.cli  # noqa: F401  registers the schemas
from narmax_ctrl import correlation, data, models, offline, validation
from narmax_ctrl.models.kinds import PolynomialKind
from narmax_ctrl.models.polynomial import PolyNarx, features, free_run_poly
from narmax_ctrl.offline import OfflineSettings, estimation
from narmax_ctrl.offline.cache import objects
from narmax_ctrl.offline.evaluation import segments
from narmax_ctrl.plants import BuckConverter

PLANTS = {"full": [], "delay_only": ["plant.uncertainty=false"], "drift_only": ["plant.delay=false"]}
NOMINAL = ["plant.uncertainty=false", "plant.delay=false"]
SIM_ERROR_EVALUATIONS = 30  # the most free runs of the `sim_error` refinement


def records(seed: int, overrides: list[str]) -> tuple[BuckConverter, OfflineSettings, offline.IdentificationData]:
    """One seed's plant, offline settings (the polynomial, unconstrained unless `overrides` set `max_zero`:
    they come last, so they win) and identification records."""
    base = [f"seed={seed}", "offline.model.kind=polynomial", "offline.model.poly.max_zero=null"]
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfg = OmegaConf.to_object(compose("train_offline", overrides=[*base, *overrides]))
    plant, reference, settings = objects(cfg)
    return plant, settings, offline.identification_data(plant, reference, settings, np.random.default_rng(seed))


def identified(seed: int, overrides: list[str]) -> tuple[PolyNarx, offline.IdentificationData]:
    """The polynomial model of one seed's records (as `records`), and the records."""
    _, settings, d = records(seed, overrides)
    fit = PolynomialKind().fit(settings, d, None)
    return fit.model, fit.data


def echo(y: np.ndarray, k: int, a: float) -> tuple[float, float]:
    """`y(t_k - a Ts)` by linear interpolation between samples, as `(c, r)` with `y(t_k - a Ts) = c y_k + r`
    (`c` is nonzero only for `a < 1`, where the echo falls between `y_{k-1}` and `y_k` itself)."""
    j, f = int(np.floor(a)), a - np.floor(a)
    if j == 0:
        return 1.0 - f, f * y[k - 1]
    return 0.0, (1.0 - f) * y[k - j] + f * y[k - j - 1]


def with_known_echo(seed: int) -> float:
    """Grey-box: the full plant's echo `zeta v_o(t - tau(t))` taken as known (the plant's zeta and delay
    schedule, the output interpolated between samples). The polynomial is identified on the undelayed
    output `w_k = y_k - zeta y(t_k - tau(t_k))` of the record; its free run on the test part gives `w`, and
    the output is rebuilt sample by sample, `y_k = w_k + zeta y(t_k - tau(t_k))` from the rebuilt outputs
    (solved for `y_k` where the delay is under one period). Test NRMSE against the measured output."""
    plant, settings, d = records(seed, [])
    Ts, zeta, n = plant.Ts, plant.zeta, len(d.y)
    lag = [plant.tau(k * Ts) / Ts for k in range(n)]
    start = int(np.ceil(max(lag))) + 1
    w = d.y.copy()
    for k in range(start, n):
        c, r = echo(d.y, k, lag[k])
        w[k] = d.y[k] - zeta * (c * d.y[k] + r)
    X, Y, _ = data.regressors(d.u, w, d.lags, settings.model.S_u, settings.model.S_y)  # the rows of d.k
    keep = d.k >= start + d.lags.max_lag  # rows whose regressors all come from rebuilt samples: all but the first
    n0 = int((~keep).sum())
    parts = {p: slice(max(sl.start - n0, 0), sl.stop - n0) for p, sl in d.parts.items()}
    X, Y, k_all = X[keep], Y[keep], d.k[keep]
    dw = dataclasses.replace(d, y=w, X=X, Y=Y, k=k_all, parts=parts,
                             Xs=offline.identification.tensors({p: X[sl] for p, sl in parts.items()}),
                             Ys=offline.identification.tensors({p: Y[sl] for p, sl in parts.items()}))  # fmt: skip
    model = PolynomialKind().fit(settings, dw, None).model
    k_test = k_all[parts["test"]]
    a, m = int(k_test[0]), model.max_lag
    with np.errstate(all="ignore"):
        w_hat = free_run_poly(model.theta.detach().numpy()[None], model.index, d.u[a - m :], w[a - m : a],
                              model.u_lags, model.y_lags, model.S_u, model.S_y)[0]  # fmt: skip
    y_hat = d.y.copy()  # measured before the test part (the initial conditions), rebuilt from it on
    for i, k in enumerate(range(a, n)):
        c, r = echo(y_hat, k, lag[k])
        y_hat[k] = (w_hat[i] + zeta * r) / (1.0 - zeta * c)
    return validation.nrmse(d.y[a:], y_hat[a:])


def test_nrmse(model: PolyNarx, d: offline.IdentificationData) -> float:
    k = d.k[d.parts["test"]]
    return offline.model_metrics(model, d.u, d.y, k, d.Xs["test"])["free_run_nrmse"]


def refined_by_simulation_error(model: PolyNarx, d: offline.IdentificationData) -> float:
    """Test NRMSE after fitting the coefficients to the training part's free run (`estimation.output_error`)."""
    lags = data.Lags(model.u_lags, model.y_lags)
    theta = estimation.output_error(model.theta.detach().numpy(), model.index, d.u, d.y, d.k[d.parts["train"]], lags,
                                   model.S_u, model.S_y, SIM_ERROR_EVALUATIONS)  # fmt: skip
    with torch.no_grad():
        model.theta.copy_(torch.as_tensor(theta))
    return test_nrmse(model, d)


def with_echo_windows(model: PolyNarx, d: offline.IdentificationData, windows: int, width: int) -> float:
    """Test NRMSE of the chosen terms plus input averages over lag windows (exogenous: exact in a free run)."""
    cs = np.r_[0.0, np.cumsum(d.u)]
    n = np.arange(len(d.u))
    W = np.stack([(cs[np.maximum(n - lo + 1, 0)] - cs[np.maximum(n - lo - width + 1, 0)]) / width
                  for lo in range(1, windows * width, width)], -1)  # fmt: skip
    P = features(d.X, model.index)
    tr = d.parts["train"]
    sol = np.linalg.lstsq(np.hstack([P[tr], W[d.k[tr]]]), model.S_y * d.Y[tr], rcond=None)[0]
    theta, w = sol[: P.shape[1]], sol[P.shape[1] :]
    sq, count, m = 0.0, 0, model.max_lag
    k_test = d.k[d.parts["test"]]
    for a, b in segments(k_test, m):
        yh = d.y[a:b].copy()
        for k in range(a + m, b):
            x = np.r_[[model.S_u * d.u[k - i] for i in model.u_lags], [model.S_y * yh[k - a - j] for j in model.y_lags]]
            yh[k - a] = (features(x[None], model.index)[0] @ theta + W[k] @ w) / model.S_y
        sq += float(((yh[m:] - d.y[a + m : b]) ** 2).sum())
        count += b - a - m
    return float(np.sqrt(sq / count) / np.std(d.y[k_test]))


def verdict(u: np.ndarray, e: np.ndarray) -> str:
    """The correlation tests of residuals `e`: `passed|failed (band): name outside/max|value| ...`."""
    c = correlation.correlation_tests(u, e)
    tests = " ".join(f"{name} {t['n_outside']}/{t['max_abs']:.3f}" for name, t in c["tests"].items())
    return f"{'passed' if c['passed'] else 'failed'} (band {c['band']:.3f}): {tests}"


def residual_tests(model: PolyNarx, d: offline.IdentificationData) -> str:
    """The correlation tests on the test part's residuals: one step, or the free run's for an output-error
    model (`model.poly.output_error`)."""
    k = d.k[d.parts["test"]]
    m = offline.model_metrics(model, d.u, d.y, k, d.Xs["test"])
    return verdict(d.u[k], d.y[k] - m["_" + models.residuals(model)])  # "_one_step" or "_free_run"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--windows", type=int, default=8)
    ap.add_argument("--width", type=int, default=25)
    ap.add_argument("--noise", type=float, default=0.01, help="measurement noise of the residual tests' record [V]")
    ap.add_argument("--noise-lags", default="1,2,3,4", help="the noise terms' lags there (empty: none)")
    ap.add_argument("--residual-overrides", nargs="*", default=[], help="more overrides there (model.poly.*)")
    ap.add_argument("--output-error", action="store_true", help="there: offline.model.poly.output_error=true")
    ap.add_argument("--residuals-only", action="store_true", help="only the residual tests")
    ap.add_argument("--json", help="write the per-seed figures here")
    a = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    torch.set_num_threads(1)
    rows: dict[str, list[float]] = {}
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        for name, overrides in ({} if a.residuals_only else PLANTS).items():
            model, d = identified(seed, overrides)
            rows.setdefault(name, []).append(test_nrmse(model, d))
            if name == "full":
                rows.setdefault("echo_windows", []).append(with_echo_windows(model, d, a.windows, a.width))
                rows.setdefault("sim_error", []).append(refined_by_simulation_error(model, d))
                rows.setdefault("known_echo", []).append(with_known_echo(seed))
        if rows:
            print(f"seed {seed}: " + ", ".join(f"{k} {v[-1]:.4g}" for k, v in rows.items()), flush=True)
        noisy = [
            *NOMINAL,
            f"plant.noise_std={a.noise}",
            f"offline.model.poly.noise_lags=[{a.noise_lags}]",
            *a.residual_overrides,
        ]
        model, d = identified(seed, noisy + (["offline.model.poly.output_error=true"] if a.output_error else []))
        tests = residual_tests(model, d)
        print(f"seed {seed}: residual tests, nominal plant, noise {a.noise} V: {tests}", flush=True)
        if a.output_error:  # the record's own noise: the same record without it, the same input
            clean = records(seed, NOMINAL)[2]
            k = d.k[d.parts["test"]]
            print(f"seed {seed}: the record's noise itself: {verdict(d.u[k], d.y[k] - clean.y[k])}", flush=True)
    print("\n| case | per seed | median |\n|---|---|---|")
    for name, v in rows.items():
        print(f"| {name} | {' / '.join(f'{x:.4g}' for x in v)} | {statistics.median(v):.4g} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
