"""The offline stage (Section 3.2, Steps 1-3): data -> plant model -> inverse controller -> checkpoints.

`train_offline(cfg, out_dir)` is the Hydra-free pipeline behind `train-offline`:

1. excite the full plant (1b) and check condition (27) and the input coverage;
2. fit `NarxPlant` (28) by RLO on series-parallel regressors, evaluate it
   one-step and free-run (30) on the test part, beside a least-squares ARX;
3. fit `FuzzyController` (6a) as an inverse by RLO, `direct` on the exchanged
   pairs (29) or `specialized` through the frozen model, and check its
   structure (sum of sensitivities to past inputs, `du/dy_k` against `1/b0`);
4. write checkpoints into the cache folder of this configuration's hash and
   the run folder, with metrics, figures and TensorBoard events.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from . import artifacts, checkpoint, data, excitation, rlo
from .config import ConfigError, ControllerCfg, ExcitationCfg, ModelCfg, RLOCfg, TrainOfflineConfig, validate
from .experiment import make_plant, make_reference
from .models import FuzzyController, NarxPlant
from .pso import PSOSettings

log = logging.getLogger(__name__)

PLANT_MODEL, CONTROLLER = "plant_model", "controller"


# -- configuration -> objects ------------------------------------------------------------------------
def config_hash(cfg: TrainOfflineConfig) -> str:
    """Hash of everything the offline stage depends on (not logging, not where files go)."""
    parts = {k: dataclasses.asdict(getattr(cfg, k)) for k in ("plant", "scenario", "excitation", "data", "model",
                                                              "controller")}  # fmt: skip
    for key in ("name", "load_step", "vin_step", "duration", "report_dt"):  # online-only parts and the label
        parts["scenario"].pop(key, None)
    parts |= {"seed": cfg.seed, "checkpoint_format": checkpoint.FORMAT_VERSION}
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]


def rlo_settings(c: RLOCfg, seed: int, key: str) -> rlo.RLOSettings:
    try:
        base = PSOSettings.variant(c.pso.variant, v_max=c.pso.v_max)
        pso = dataclasses.replace(
            base,
            **{k: getattr(c.pso, k) for k in ("inertia", "c1", "c2", "per_dimension") if getattr(c.pso, k) is not None},
        )
        s = rlo.RLOSettings(
            particles=c.particles, iterations=c.iterations, epochs=c.epochs, lr=c.lr, rho=c.rho, mode=c.mode,
            final_epochs=c.final_epochs, final_optimizer=c.final_optimizer, final_lr_ratio=c.final_lr_ratio,
            pso=pso, seed=seed,
        )  # fmt: skip
        s.check()
    except ValueError as exc:
        raise ConfigError(f"{key}.{exc}") from exc
    return s


def make_model(c: ModelCfg) -> NarxPlant:
    try:
        return NarxPlant(c.u_lags, c.y_lags, c.hidden, c.S_u, c.S_y, c.activation)
    except ValueError as exc:
        raise ConfigError(f"model.{exc}") from exc


def make_controller(c: ControllerCfg, S_u: float, S_y: float, u_bounds: tuple[float, float], generator=None):
    try:
        return FuzzyController(c.p, c.q, c.n, c.M, S_u, S_y, u_bounds, c.width_floor, generator=generator)
    except ValueError as exc:
        raise ConfigError(f"controller.{exc}") from exc


def excitation_signal(c: ExcitationCfg, rng: np.random.Generator, Ts: float, levels: tuple[float, float]) -> np.ndarray:
    lo, hi = levels
    params: dict[str, Any] = {"lo": lo, "hi": hi}
    if c.kind == "blocks":
        params |= {k: getattr(c, k) for k in ("block_s", "fast_hold_min", "fast_hold_max", "fast_amp",
                                              "slow_hold_min_s", "slow_hold_max_s", "lp_tau_s")}  # fmt: skip
    elif c.kind == "aprbs":
        params |= {"hold_min": c.hold_min, "hold_max": c.hold_max}
    elif c.kind == "multisine":
        params |= {"f_min": c.f_min, "f_max": c.f_max, "n_freqs": c.n_freqs}
    elif c.kind == "chirp":
        params |= {"f0": c.f_min, "f1": c.f_max}
    try:
        return excitation.make(c.kind, rng, c.n_samples, Ts, **params)
    except ValueError as exc:
        raise ConfigError(f"excitation: {exc}") from exc


# -- RLO problems ------------------------------------------------------------------------------------
def _seeded(make, generator: torch.Generator) -> nn.Module:
    torch.manual_seed(int(torch.randint(0, 2**31 - 1, (1,), generator=generator)))
    return make()


class NarxProblem(rlo.Problem):
    """Series-parallel fit of eq. (28): MSE in scaled units, errors in volts.

    `Xi_1` is the one-step MAE on the training part; `Xi_2` on the validation
    part is the free-run (30) MAE when `val_free_run` (the model runs
    recurrently online, so that is the error that matters; a model can be good
    one step ahead and unstable in parallel), else one-step.
    """

    def __init__(self, model_cfg: ModelCfg, X: dict[str, torch.Tensor], Y: dict[str, torch.Tensor], loader,
                 val_run: tuple[np.ndarray, np.ndarray] | None = None) -> None:  # fmt: skip
        self.cfg, self.X, self.Y, self.loader = model_cfg, X, Y, loader
        self.val_run = val_run  # (u segment, y segment) of the validation part, with max_lag leading samples

    def make(self, generator: torch.Generator) -> nn.Module:
        return _seeded(lambda: make_model(self.cfg), generator)

    def batches(self):
        return self.loader

    def full_batches(self):
        return [((self.X["train"], self.Y["train"]), 1.0)]

    def loss(self, models: rlo.StackedModules, batch) -> torch.Tensor:
        x, y = batch
        return ((models(x) - y) * self.cfg.S_y).pow(2).mean(-1)

    def mae(self, models: rlo.StackedModules, part: str) -> torch.Tensor:
        if part == "val" and self.val_run is not None:
            u, y = self.val_run
            yhat = free_run_stacked(models.params, u, y, self.cfg)
            m = len(y) - yhat.shape[1]
            return torch.as_tensor(np.abs(yhat - y[m:]).mean(-1))
        return (models(self.X[part]) - self.Y[part]).abs().mean(-1)


def free_run_stacked(params: dict[str, torch.Tensor], u: np.ndarray, y: np.ndarray, c: ModelCfg) -> np.ndarray:
    """Parallel simulation (30) of `H` stacked `NarxPlant`s at once (NumPy float64); `(H, len(u) - max_lag)`.

    Diverging particles saturate at a large finite value, so they score badly instead of overflowing.
    """
    W1 = params["hidden.weight"].detach().double().numpy()  # (H, h, n_in)
    b1 = params["hidden.bias"].detach().double().numpy()  # (H, h)
    w2 = params["out.weight"].detach().double().numpy()[:, 0]  # (H, h)
    b2 = params["out.bias"].detach().double().numpy()[:, 0]  # (H,)
    act = {"tanh": np.tanh, "relu": lambda v: np.maximum(v, 0.0), "sigmoid": lambda v: 1 / (1 + np.exp(-v))}[
        c.activation
    ]
    m = max(*c.u_lags, *c.y_lags)
    H, n = W1.shape[0], len(u)
    Wu, Wy = W1[:, :, : len(c.u_lags)], W1[:, :, len(c.u_lags) :]
    U = np.stack([c.S_u * u[m - i : n - i] for i in c.u_lags], -1)  # (n - m, n_u)
    drive = np.einsum("hjk,tk->thj", Wu, U) + b1  # (n - m, H, h): the input part of every step at once
    yh = np.empty((H, n))
    yh[:, :m] = y[:m]
    bound = 1e3 * (np.max(np.abs(y)) + 1.0)
    for k in range(m, n):
        ylag = np.stack([yh[:, k - j] for j in c.y_lags], -1) * c.S_y  # (H, n_y)
        z = drive[k - m] + np.einsum("hjk,hk->hj", Wy, ylag)
        yh[:, k] = np.clip(((w2 * act(z)).sum(-1) + b2) / c.S_y, -bound, bound)
    return yh[:, m:]


class DirectInverseProblem(rlo.Problem):
    """The paper's inverse fit (29): `u_k` from `[y_k, ..., y_{k-p}, u_{k-1}, ..., u_{k-q}]`."""

    def __init__(self, make_ctrl, h_bounds, D: dict[str, torch.Tensor], U: dict[str, torch.Tensor], loader) -> None:
        self.make_ctrl, self.h_bounds, self.D, self.U, self.loader = make_ctrl, h_bounds, D, U, loader

    def make(self, generator: torch.Generator) -> nn.Module:
        return self.make_ctrl(generator)

    def batches(self):
        return self.loader

    def full_batches(self):
        return [((self.D["train"], self.U["train"]), 1.0)]

    def loss(self, models: rlo.StackedModules, batch) -> torch.Tensor:
        d, u = batch
        return (models(d) - u).pow(2).mean(-1)

    def mae(self, models: rlo.StackedModules, part: str) -> torch.Tensor:
        return (models(self.D[part]) - self.U[part]).abs().mean(-1)

    def project(self, params: dict[str, torch.Tensor]) -> None:
        _project_consequents(params, self.h_bounds)


def _project_consequents(params: dict[str, torch.Tensor], h_bounds: tuple[float, float]) -> None:
    """Stacked consequents onto `[S_u u_L, S_u u_U]` (as `FuzzyController.project_` does for one model)."""
    params["consequents"].data.clamp_(*h_bounds)


class SpecializedInverseProblem(rlo.Problem):
    """Specialised inverse learning (Psaltis et al.): train `C_F` through the frozen plant model.

    For each recorded `k`, the controller sees the training data vector
    `d_k = [y_k, ..., y_{k-p}, u_{k-1}, ..., u_{k-q}]` (6b); its output replaces
    `u_k` in the model's regressor, and the loss is the model's one-step miss
    `(S_y (P(C_F(d_k), u_{k-1}, ..., y_{k-1}, ...) - y_k))^2`. The controller
    thus learns to invert the *model*: the unmodelled part of the measured `y_k`
    (the delayed echo) no longer sits in a regressor of the target `u_k`, which
    in the direct fit (29) shrinks `du/dy_k` (errors in variables). Errors in
    volts.
    """

    def __init__(self, make_ctrl, h_bounds, model: NarxPlant, D: dict[str, torch.Tensor], X: dict[str, torch.Tensor],
                 Y: dict[str, torch.Tensor], loader) -> None:  # fmt: skip
        self.make_ctrl, self.h_bounds, self.model, self.loader = make_ctrl, h_bounds, model, loader
        self.D, self.X, self.Y = D, X, Y
        for p in model.parameters():
            p.requires_grad_(False)
        self.i_u0 = model.u_lags.index(0)

    def make(self, generator: torch.Generator) -> nn.Module:
        return self.make_ctrl(generator)

    def batches(self):
        return self.loader

    def full_batches(self):
        return [((self.D["train"], self.X["train"], self.Y["train"]), 1.0)]

    def errors(self, models: rlo.StackedModules, d: torch.Tensor, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        u = models(d)  # (H, B)
        x = x.expand(models.H, *x.shape).clone()
        x[..., self.i_u0] = u * self.model.S_u
        return self.model(x) - y

    def loss(self, models: rlo.StackedModules, batch) -> torch.Tensor:
        return (self.errors(models, *batch) * self.model.S_y).pow(2).mean(-1)

    def mae(self, models: rlo.StackedModules, part: str) -> torch.Tensor:
        return self.errors(models, self.D[part], self.X[part], self.Y[part]).abs().mean(-1)

    def project(self, params: dict[str, torch.Tensor]) -> None:
        _project_consequents(params, self.h_bounds)


# -- evaluation --------------------------------------------------------------------------------------
def model_metrics(model: NarxPlant, u: np.ndarray, y: np.ndarray, k_test: np.ndarray, X_test: torch.Tensor,
                  predict=None) -> dict[str, Any]:  # fmt: skip
    """One-step and free-run errors on the test part. NRMSE = RMSE / std(y_test)."""
    y_test = y[k_test]
    sd = float(np.std(y_test))
    with torch.no_grad():
        one = model(X_test).double().numpy() if predict is None else predict(X_test.double().numpy())
    k0, m = int(k_test[0]), max(*model.u_lags, *model.y_lags)
    seg = slice(k0 - m, int(k_test[-1]) + 1)
    free = model.free_run(u[seg], y[k0 - m : k0])[m:]
    e1, ef = one - y_test, free - y_test
    return {
        "one_step_rmse": float(np.sqrt(np.mean(e1**2))),
        "one_step_nrmse": float(np.sqrt(np.mean(e1**2)) / sd),
        "free_run_rmse": float(np.sqrt(np.mean(ef**2))),
        "free_run_nrmse": float(np.sqrt(np.mean(ef**2)) / sd),
        "sum_abs_emod_test": float(np.sum(np.abs(ef))),
        "sum_abs_emod_one_step_test": float(np.sum(np.abs(e1))),
        "max_abs_emod_test": float(np.max(np.abs(ef))),
        "_one_step": one,
        "_free_run": free,
    }


class LinearARX:
    """Least-squares ARX on the same regressors, with a bias: the baseline the network must beat."""

    def __init__(self, X: np.ndarray, Y: np.ndarray, lags: NarxPlant) -> None:
        A = np.hstack([X, np.ones((X.shape[0], 1))])
        self.theta = np.linalg.lstsq(A, Y, rcond=None)[0]
        self.u_lags, self.y_lags, self.S_u, self.S_y = lags.u_lags, lags.y_lags, lags.S_u, lags.S_y

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return X @ self.theta[:-1] + self.theta[-1]

    def free_run(self, u: np.ndarray, y_init: np.ndarray) -> np.ndarray:
        from .models.narx import simulate_parallel

        w, b = self.theta[:-1], float(self.theta[-1])
        return simulate_parallel(lambda x: float(w @ x) + b, u, y_init, self.u_lags, self.y_lags, self.S_u, self.S_y)


def inverse_structure(ctrl: FuzzyController, model: NarxPlant, D: torch.Tensor, X: torch.Tensor) -> dict[str, Any]:
    """Acceptance of a controller on its structure, not its fit.

    `S` = sum of `du_k/du_{k-i}` (a true inverse has `S < 1`; "repeat the last
    u" has `S ~ 1`); `du/dy_k` against `1/b0`, `b0 = d yhat_k / d u_k` of the
    model; medians over the test data. Accepted: `S < 1` and
    `b0 * du/dy_k` in `[0.5, 2]`.
    """
    D = D.detach().clone().requires_grad_(True)
    (gd,) = torch.autograd.grad(ctrl(D).sum(), D)
    X = X.detach().clone().requires_grad_(True)
    (gx,) = torch.autograd.grad(model(X).sum(), X)
    du_dy = gd[:, 0] * ctrl.S_y  # per volt
    S = gd[:, ctrl.p + 1 :].sum(-1) * ctrl.S_u
    b0 = gx[:, model.u_lags.index(0)] * model.S_u if 0 in model.u_lags else torch.full_like(du_dy, math.nan)
    s_med, dy_med, b0_med = float(S.median()), float(du_dy.median()), float(b0.median())
    ratio = dy_med * b0_med
    return {"sum_past_u_sensitivity": s_med, "du_dy": dy_med, "b0": b0_med, "inverse_gain_ratio": ratio,
            "accepted": bool(s_med < 1.0 and 0.5 <= ratio <= 2.0)}  # fmt: skip


# -- the pipeline ------------------------------------------------------------------------------------
@dataclass
class IdentificationData:
    """The record of Step 1 and the model's regressors, split in time order."""

    u: np.ndarray
    y: np.ndarray
    r: np.ndarray  # one period of the reference the data were checked against
    u_needed: np.ndarray
    levels: tuple[float, float]
    report: data.ExcitationReport
    lags: data.Lags
    X: np.ndarray
    Y: np.ndarray
    k: np.ndarray
    parts: dict[str, slice]
    Xs: dict[str, torch.Tensor]
    Ys: dict[str, torch.Tensor]


def identification_data(cfg: TrainOfflineConfig, plant, reference, rng: np.random.Generator) -> IdentificationData:
    """Step 1: excite the plant, check condition (27) and the input coverage, build the regressors (28)."""
    Ts, u_bounds = cfg.plant.Ts, (cfg.scenario.u_min, cfg.scenario.u_max)
    period = reference.period or cfg.excitation.n_samples * Ts
    r = reference(np.arange(1, round(period / Ts) + 1) * Ts)
    u_needed = np.asarray(plant.steady_input(r))
    ex = cfg.excitation
    lo = ex.lo if ex.lo is not None else max(u_bounds[0], float(u_needed.min()) - ex.margin)
    hi = ex.hi if ex.hi is not None else min(u_bounds[1], float(u_needed.max()) + ex.margin)
    u, y = data.collect(plant, excitation_signal(ex, rng, Ts, (lo, hi)))
    try:
        report = data.check_excitation(u, y, r, u_needed, u_bounds, y_tol_frac=cfg.data.y_tol_frac,
                                       u_tol=cfg.data.u_tol)  # fmt: skip
    except data.DataCoverageError as exc:
        raise ConfigError(f"excitation: {exc}") from exc
    log.info("excitation %s in [%.3f, %.3f]: y in [%.2f, %.2f] V", ex.kind, lo, hi, y.min(), y.max())
    lags = data.Lags(tuple(cfg.model.u_lags), tuple(cfg.model.y_lags))
    X, Y, k = data.regressors(u, y, lags, cfg.model.S_u, cfg.model.S_y)
    parts = dict(zip(("train", "val", "test"), data.split(len(k), cfg.data.split), strict=True))
    Xs, Ys = _tensors({p: X[s] for p, s in parts.items()}), _tensors({p: Y[s] for p, s in parts.items()})
    return IdentificationData(u, y, r, u_needed, (lo, hi), report, lags, X, Y, k, parts, Xs, Ys)


def narx_problem(cfg: TrainOfflineConfig, d: IdentificationData) -> NarxProblem:
    """Step 2 as an RLO problem: shuffled training pairs, validation free run."""
    loader = data.make_loader(d.X[d.parts["train"]], d.Y[d.parts["train"]], cfg.data.batch_size, cfg.seed)
    kv, m = d.k[d.parts["val"]], d.lags.max_lag
    val_run = (d.u[kv[0] - m : kv[-1] + 1], d.y[kv[0] - m : kv[-1] + 1])
    return NarxProblem(cfg.model, d.Xs, d.Ys, loader, val_run if cfg.model.val_free_run else None)


@dataclass
class OfflineResult:
    model: NarxPlant
    controller: FuzzyController
    metrics: dict[str, Any]
    cache_dir: Path
    config_hash: str


def _tensors(arrays: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    return {k: torch.as_tensor(v, dtype=torch.float32) for k, v in arrays.items()}


def train_offline(cfg: TrainOfflineConfig, out_dir: Path, writer=None) -> OfflineResult:
    """Run the offline stage; checkpoints go to the cache folder and `out_dir`."""
    validate(cfg)
    t_start = time.perf_counter()
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    Ts = cfg.plant.Ts
    plant = make_plant(cfg.plant, Ts, cfg.seed)
    reference = make_reference(cfg.scenario.reference)
    u_bounds = (cfg.scenario.u_min, cfg.scenario.u_max)
    model_rlo = rlo_settings(cfg.model.rlo, cfg.seed, "model.rlo")
    ctrl_rlo = rlo_settings(cfg.controller.rlo, cfg.seed + 1, "controller.rlo")
    if cfg.controller.training not in ("direct", "specialized"):
        raise ConfigError(f"controller.training must be 'direct' or 'specialized' (got {cfg.controller.training!r})")
    make_model(cfg.model)  # structure errors surface here, before any simulation
    make_controller(cfg.controller, cfg.model.S_u, cfg.model.S_y, u_bounds)
    try:
        data.Lags(tuple(cfg.model.u_lags), tuple(cfg.model.y_lags))
        data.split(1000, cfg.data.split)
    except ValueError as exc:
        raise ConfigError(f"model/data: {exc}") from exc
    artifacts.check_writable(out_dir)
    h = config_hash(cfg)
    cache = Path(cfg.cache_dir).expanduser() / h
    artifacts.check_writable(cache.parent)

    # Step 1: excitation and data ---------------------------------------------------------------------
    d = identification_data(cfg, plant, reference, rng)
    u, y, X, Y, k, parts, Xs = d.u, d.y, d.X, d.Y, d.k, d.parts, d.Xs

    # Step 2: plant model ------------------------------------------------------------------------------
    log.info("plant model: RLO with %d particles x %d iterations", model_rlo.particles, model_rlo.iterations)
    problem_m = narx_problem(cfg, d)
    res_m = rlo.train(problem_m, model_rlo, cfg.progress, "plant model")
    model: NarxPlant = res_m.model
    if res_m.interrupted:
        _save_partial(out_dir, cfg, h, {"model": res_m}, {PLANT_MODEL: model})
    mm = model_metrics(model, u, y, k[parts["test"]], Xs["test"])
    arx = LinearARX(X[parts["train"]], Y[parts["train"]], model)
    am = model_metrics(arx, u, y, k[parts["test"]], Xs["test"], predict=arx)
    log.info(
        "plant model: free-run NRMSE %.4g (ARX %.4g), one-step %.4g (ARX %.4g) in %.1f s",
        mm["free_run_nrmse"],
        am["free_run_nrmse"],
        mm["one_step_nrmse"],
        am["one_step_nrmse"],
        res_m.fit_s,
    )

    # Step 3: inverse controller ----------------------------------------------------------------------
    c = cfg.controller

    def new_ctrl(generator: torch.Generator | None = None) -> FuzzyController:
        return make_controller(c, cfg.model.S_u, cfg.model.S_y, u_bounds, generator)

    h_bounds = (u_bounds[0] * cfg.model.S_u, u_bounds[1] * cfg.model.S_u)  # the consequents' range (u = h / S_u)
    D, Uk, kd = data.inverse_pairs(u, y, c.p, c.q, cfg.model.S_u, cfg.model.S_y)
    dparts = dict(zip(("train", "val", "test"), data.split(len(kd), cfg.data.split), strict=True))
    Ds, Us = _tensors({p: D[s] for p, s in dparts.items()}), _tensors({p: Uk[s] for p, s in dparts.items()})
    if c.training == "direct":
        dl = data.make_loader(D[dparts["train"]], Uk[dparts["train"]], cfg.data.batch_size, cfg.seed)
        problem: rlo.Problem = DirectInverseProblem(new_ctrl, h_bounds, Ds, Us, dl)
    else:  # align the controller's data vectors with the model's regressors on the same k
        k_common = np.intersect1d(k, kd)
        Dc, Xc, Yc = D[np.searchsorted(kd, k_common)], X[np.searchsorted(k, k_common)], y[k_common]
        cparts = dict(zip(("train", "val", "test"), data.split(len(k_common), cfg.data.split), strict=True))
        Dt, Xt, Yt = (_tensors({p: A[sl] for p, sl in cparts.items()}) for A in (Dc, Xc, Yc))
        loader_c = torch.utils.data.DataLoader(
            torch.utils.data.TensorDataset(Dt["train"], Xt["train"], Yt["train"]), batch_size=cfg.data.batch_size,
            shuffle=True, generator=torch.Generator().manual_seed(cfg.seed),
        )  # fmt: skip
        problem = SpecializedInverseProblem(new_ctrl, h_bounds, model, Dt, Xt, Yt, loader_c)
    log.info(
        "controller (%s): RLO with %d particles x %d iterations", c.training, ctrl_rlo.particles, ctrl_rlo.iterations
    )
    res_c = rlo.train(problem, ctrl_rlo, cfg.progress, "controller")
    ctrl: FuzzyController = res_c.model
    if res_c.interrupted:
        _save_partial(out_dir, cfg, h, {"model": res_m, "controller": res_c},
                      {PLANT_MODEL: model, CONTROLLER: ctrl}, {"model": mm, "arx": am})  # fmt: skip
    for p in model.parameters():
        p.requires_grad_(True)
    with torch.no_grad():
        u_fit = ctrl(Ds["test"]).double().numpy()
    structure = inverse_structure(ctrl, model, Ds["test"], Xs["test"])
    log.info(
        "controller: S = %.3f, du/dy = %.4g /V, 1/b0 = %.4g /V -> %s",
        structure["sum_past_u_sensitivity"],
        structure["du_dy"],
        1 / structure["b0"],
        "accepted" if structure["accepted"] else "NOT accepted",
    )

    metrics: dict[str, Any] = {
        "config_hash": h,
        "excitation": d.report.as_dict() | {"lo": d.levels[0], "hi": d.levels[1]},
        "model": {k_: v for k_, v in mm.items() if not k_.startswith("_")},
        "arx": {k_: v for k_, v in am.items() if not k_.startswith("_")},
        "one_step_nrmse": mm["one_step_nrmse"],
        "free_run_nrmse": mm["free_run_nrmse"],
        "sum_abs_emod_test": mm["sum_abs_emod_test"],
        "controller_training": c.training,
        "controller_fit_rmse": float(np.sqrt(np.mean((u_fit - Uk[dparts["test"]]) ** 2))),
        "controller_structure": structure,
        "model_fit_s": res_m.fit_s,
        "controller_fit_s": res_c.fit_s,
        "model_fitness": res_m.fitness,
        "controller_fitness": res_c.fitness,
        "model_pso_history": res_m.history,
        "controller_pso_history": res_c.history,
    }
    metrics["fit_s"] = time.perf_counter() - t_start
    cfg_dict = dataclasses.asdict(cfg)

    def write(folder: Path) -> None:
        checkpoint.save(
            folder / f"{PLANT_MODEL}.pt", PLANT_MODEL, model, model.structure(), cfg_dict, h, metrics["model"]
        )
        checkpoint.save(folder / f"{CONTROLLER}.pt", CONTROLLER, ctrl, ctrl.structure(), cfg_dict, h, structure)
        artifacts.write_json(folder / "metrics.json", metrics)

    write(out_dir)
    artifacts.replace_folder(cache, write)  # the cache entry appears whole or not at all
    _write_offline_outputs(out_dir, cfg, metrics, res_m, res_c, y, k[parts["test"]], mm, Uk[dparts["test"]], u_fit,
                           writer)  # fmt: skip
    return OfflineResult(model, ctrl, metrics, cache, h)


def _save_partial(out_dir: Path, cfg: TrainOfflineConfig, h: str, results: dict[str, rlo.RLOResult],
                  models: dict[str, nn.Module], metrics: dict[str, Any] | None = None) -> None:  # fmt: skip
    """Ctrl-C: keep what was trained (best so far) in the run folder, never in the cache; then stop."""
    from . import tb

    cfg_dict = dataclasses.asdict(cfg)
    for kind, m in models.items():
        checkpoint.save(out_dir / f"{kind}.pt", kind, m, m.structure(), cfg_dict, h, {"interrupted": True})
    partial = {"interrupted": True, "config_hash": h, "finished": [k for k, r in results.items() if not r.interrupted],
               "pso_history": {k: r.history for k, r in results.items()}}  # fmt: skip
    for part, m in (metrics or {}).items():
        partial[part] = {k: v for k, v in m.items() if not k.startswith("_")}
    tb.write_offline(out_dir / "tb", results, {}, tb.flatten(cfg), None)
    artifacts.write_json(out_dir / "metrics.json", partial)
    log.warning("interrupted: the partial offline stage is in %s (not cached)", out_dir.resolve())
    raise KeyboardInterrupt


def _write_offline_outputs(out_dir, cfg, metrics, res_m, res_c, y, k_test, mm, u_test, u_fit, writer) -> None:
    from . import plots, tb

    Ts = cfg.plant.Ts
    figs = {
        "model_fit": plots.model_fit_figure(k_test * Ts + Ts, y[k_test], mm["_one_step"], mm["_free_run"]),
        "controller_fit": plots.inverse_fit_figure(k_test * Ts + Ts, u_test, u_fit, cfg.controller.training),
        "fitness": plots.fitness_figure({"plant model": res_m.history, "controller": res_c.history}),
    }
    (out_dir / "figures").mkdir(parents=True, exist_ok=True)
    for name, fig in figs.items():
        fig.savefig(out_dir / "figures" / f"{name}.png", dpi=120)
    tb.write_offline(out_dir / "tb", {"model": res_m, "controller": res_c}, figs, tb.flatten(cfg), metrics)
    for fig in figs.values():
        plots.close(fig)
    artifacts.write_json(out_dir / "metrics.json", metrics)


def load_checkpoints(cfg: TrainOfflineConfig, folder: Path) -> OfflineResult:
    """The offline stage saved in `folder`, checked against `cfg` (structure and configuration hash)."""
    h = config_hash(cfg)
    folder = Path(folder).expanduser().resolve()
    u_bounds = (cfg.scenario.u_min, cfg.scenario.u_max)
    model = make_model(cfg.model)
    ctrl = make_controller(cfg.controller, cfg.model.S_u, cfg.model.S_y, u_bounds)
    files = {kind: folder / f"{kind}.pt" for kind in (PLANT_MODEL, CONTROLLER)}
    ck_m = checkpoint.load(files[PLANT_MODEL], PLANT_MODEL, model.structure(), h)
    ck_c = checkpoint.load(files[CONTROLLER], CONTROLLER, ctrl.structure(), h)
    mfile = folder / "metrics.json"
    try:
        metrics = json.loads(mfile.read_text()) if mfile.is_file() else {}
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise checkpoint.CheckpointError(f"{mfile} is unreadable or corrupt: {exc}") from exc
    if not isinstance(metrics, dict) or metrics.get("interrupted"):
        raise checkpoint.CheckpointError(f"{folder} holds an interrupted train-offline (a partial stage): train again")
    if "model" not in metrics or "controller_structure" not in metrics:  # bare checkpoints: their own metrics
        metrics = {"model": ck_m["metrics"], "controller_structure": ck_c["metrics"]}
    for key, part in (("one_step_rmse", "model"), ("b0", "controller_structure")):
        value = (metrics.get(part) or {}).get(key)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise checkpoint.CheckpointError(f"{folder}: the metrics lack a positive {part}.{key} (got {value!r})")
    model = checkpoint.restore(model, ck_m, str(files[PLANT_MODEL]))
    return OfflineResult(model, checkpoint.restore(ctrl, ck_c, str(files[CONTROLLER])), metrics, folder, h)


def load_cached(cfg: TrainOfflineConfig) -> OfflineResult | None:
    """The checkpoints of this exact offline configuration from the cache, or None when absent.

    An entry that is there but unusable (truncated, corrupt, partial, not a folder) is moved aside to
    `<hash>.bad-<time>` (kept for inspection, not deleted) and reported; the caller then trains anew."""
    cache = Path(cfg.cache_dir).expanduser() / config_hash(cfg)
    if not cache.exists() and not cache.is_symlink():
        return None
    try:
        if not cache.is_dir():
            raise checkpoint.CheckpointError(f"{cache} is not a folder")
        return load_checkpoints(cfg, cache)
    except checkpoint.CheckpointError as exc:
        aside = cache.with_name(f"{cache.name}.bad-{time.strftime('%Y%m%d-%H%M%S')}")
        os.replace(cache, aside)
        log.warning("offline stage: the cache entry was unusable (%s); moved to %s, training again", exc, aside)
        return None


def load_or_train(cfg: TrainOfflineConfig, out_dir: Path) -> OfflineResult:
    """The cached offline stage of this configuration, trained first when it is not there.

    A lock file in the cache folder makes concurrent runs that need the same
    stage wait for the one that trains it, then reuse its checkpoints.
    """
    from filelock import FileLock

    cache_root = Path(cfg.cache_dir).expanduser()
    artifacts.check_writable(cache_root)
    h = config_hash(cfg)
    with FileLock(str(cache_root / f".{h}.lock")):
        cached = load_cached(cfg)
        if cached is not None:
            log.info("offline stage: reusing %s", cached.cache_dir.resolve())
            return cached
        log.info("offline stage: no cached checkpoints for hash %s; training", h)
        return train_offline(cfg, out_dir)
