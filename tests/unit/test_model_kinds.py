"""The plant-model registry (`models.kinds`): a third kind, registered here and nowhere else, goes through
the stages' dispatch (Step 1's regressors, the fit, the metrics, the checkpoint round trip, the online
Jacobians, the specialised inverse problem): the protocol is complete."""

import time

import numpy as np
import pytest
import torch
from torch import nn

from narmax_ctrl import checkpoint, rlo
from narmax_ctrl.config import ConfigError, ModelCfg
from narmax_ctrl.config.offline_checks import MODEL_KIND_KEYS
from narmax_ctrl.models import FuzzyController, NarxPlant, PolyNarx, kinds
from narmax_ctrl.models.kinds import KINDS, Fit, PlantKind, from_structure, kind_of, model_kind
from narmax_ctrl.models.narx import simulate_parallel
from narmax_ctrl.offline import OfflineSettings
from narmax_ctrl.offline.identification import record_data
from narmax_ctrl.offline.outputs import Provenance
from narmax_ctrl.offline.plant_model import fit_model
from narmax_ctrl.offline.problems import SpecializedInverseProblem
from narmax_ctrl.online import AdaptivePredictive, Case3Settings
from narmax_ctrl.records import Record

#: the linear plant the records come from: y_k = A1 y_{k-1} + A2 y_{k-2} + B0 u_k + B1 u_{k-1}
A1, A2, B0, B1 = 1.2, -0.5, 0.8, 0.3


class LinearArx(nn.Module):
    """A toy third kind: `yhat = (w . x + b) / S_y` on the scaled regressor (28)."""

    kind = "arx"
    output_error = False

    def __init__(self, u_lags=(0, 1), y_lags=(1, 2), S_u=1.0, S_y=1.0) -> None:
        super().__init__()
        self.u_lags, self.y_lags = tuple(u_lags), tuple(y_lags)
        self.S_u, self.S_y = float(S_u), float(S_y)
        self.lin = nn.Linear(len(self.u_lags) + len(self.y_lags), 1, dtype=torch.float64)

    @property
    def max_lag(self) -> int:
        return max(*self.u_lags, *self.y_lags)

    def structure(self) -> dict:
        return {"kind": self.kind, "u_lags": list(self.u_lags), "y_lags": list(self.y_lags), "S_u": self.S_u,
                "S_y": self.S_y}  # fmt: skip

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.lin(x.double()).squeeze(-1).to(x.dtype) / self.S_y

    def one_step(self, X: np.ndarray, y: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self(torch.as_tensor(X, dtype=torch.float64)).numpy()

    def free_run(self, u: np.ndarray, y_init: np.ndarray) -> np.ndarray:
        w, b = self.lin.weight.detach().numpy()[0], float(self.lin.bias.detach())
        return simulate_parallel(lambda x: (w @ x + b) / self.S_y, u, y_init, self.u_lags, self.y_lags, self.S_u,
                                 self.S_y)  # fmt: skip


class ArxJacobian:
    """Closed form of `LinearArx`: `d yhat/dx = w / S_y`, `d yhat/d[w, b] = [x, 1] / S_y`."""

    def __init__(self, model: LinearArx) -> None:
        self.u_lags, self.y_lags, self.S_u, self.S_y = model.u_lags, model.y_lags, model.S_u, model.S_y
        self.theta = torch.nn.utils.parameters_to_vector(model.parameters()).detach().numpy().copy()

    def __call__(self, x: np.ndarray) -> float:
        return float(self.theta[:-1] @ x + self.theta[-1]) / self.S_y

    def grads(self, x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        return self(x), self.theta[:-1] / self.S_y, np.r_[x, 1.0] / self.S_y

    def value_and_gain(self, x: np.ndarray, col: int) -> tuple[float, float]:
        return self(x), float(self.theta[col]) / self.S_y


class ArxKind(PlantKind):
    """Least squares on the training part; the defaults of `PlantKind` for the rest."""

    name, model_class = "arx", LinearArx

    def fit(self, s, d, model_rlo) -> Fit:
        t0 = time.perf_counter()
        tr = d.parts["train"]
        A = np.hstack([d.X[tr], np.ones((tr.stop - tr.start, 1))])
        theta = np.linalg.lstsq(A, s.model.S_y * d.Y[tr], rcond=None)[0]
        model = LinearArx(s.model.u_lags, s.model.y_lags, s.model.S_u, s.model.S_y)
        with torch.no_grad():
            model.lin.weight.copy_(torch.as_tensor(theta[None, :-1]))
            model.lin.bias.copy_(torch.as_tensor(theta[-1:]))
        return Fit(model, d, time.perf_counter() - t0)

    def jacobian(self, model: LinearArx) -> ArxJacobian:
        return ArxJacobian(model)


@pytest.fixture
def arx(monkeypatch):
    """The toy kind registered for one test."""
    monkeypatch.setitem(KINDS, "arx", ArxKind())
    return KINDS["arx"]


def arx_records(n: int = 600, noise: float = 1e-3) -> list[Record]:
    rng = np.random.default_rng(1)
    u = np.repeat(rng.uniform(-1, 1, n // 6), 6)
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = A1 * y[k - 1] + A2 * y[k - 2] + B0 * u[k] + B1 * u[k - 1]
    return [Record(u, y + rng.normal(0, noise, n), 1e-3, "arx")]


def arx_settings() -> OfflineSettings:
    return OfflineSettings(model=ModelCfg(kind="arx", u_lags=[0, 1], y_lags=[1, 2], S_u=1.0, S_y=0.5))


def test_a_registered_kind_is_fitted_and_evaluated_by_the_stage(arx, tmp_path):
    """Step 1 builds the kind's regressors and Step 2 (`plant_model.fit_model`) fits and scores the kind's model:
    the least-squares fit recovers the plant's coefficients, and no swarm means no fitness."""
    s = arx_settings()
    d = record_data(arx_records(), s)
    assert d.lags.u == (0, 1) and d.lags.y == (1, 2)  # `PlantKind.lags`: the configured lags
    fit, d2 = fit_model(s, d, None, Provenance({}, ""), tmp_path)
    assert isinstance(fit.model, LinearArx) and d2 is d
    w = fit.model.lin.weight.detach().numpy()[0]  # S_y y_k from u_k, u_{k-1}, S_y y_{k-1}, S_y y_{k-2}
    np.testing.assert_allclose(w, [B0 * s.model.S_y, B1 * s.model.S_y, A1, A2], atol=5e-3)
    assert fit.metrics["one_step_nrmse"] < 0.01 and fit.metrics["free_run_nrmse"] < 0.05
    public = fit.public()
    assert public["model_fitness"] is None and public["model_pso_history"] == []


def test_a_registered_kind_round_trips_through_a_checkpoint(arx, tmp_path):
    """Saved and loaded by the kind's structure: the same class, the same predictions; a structure the
    configuration does not ask for is refused."""
    model = LinearArx(S_y=0.5)
    path = checkpoint.save(tmp_path / "plant_model.pt", "plant_model", model, model.structure(), {}, "h")
    ck = checkpoint.load(path, "plant_model", arx.expected_structure(arx_settings().model), "h")
    back = checkpoint.restore(kinds.rebuild(ck), ck)
    assert type(back) is LinearArx and back.structure() == model.structure()
    x = torch.randn(7, 4, dtype=torch.float64)
    torch.testing.assert_close(back(x), model(x), rtol=0, atol=0)
    with pytest.raises(checkpoint.CheckpointError, match="kind = arx, but the config asks for network"):
        checkpoint.load(path, "plant_model", {"kind": "network"}, "h")


def test_a_registered_kind_gives_the_online_loop_its_jacobians(arx):
    """`AdaptivePredictive` takes the kind's closed-form evaluator, which matches autograd."""
    model = LinearArx(S_y=0.5)
    ctrl = AdaptivePredictive(1e-4, model, FuzzyController(), Case3Settings(), (-1.0, 1.0), 0.1, 1.0)
    assert isinstance(ctrl.P, ArxJacobian)
    x = torch.randn(4, dtype=torch.float64, requires_grad=True)
    yhat = model(x)
    gx, *gp = torch.autograd.grad(yhat, [x, *model.parameters()])
    y, dx, dth = ctrl.P.grads(x.detach().numpy())
    want = [yhat.item(), *gx.numpy(), *torch.cat([g.reshape(-1) for g in gp]).numpy()]
    np.testing.assert_allclose([y, *dx, *dth], want, rtol=1e-12)
    with pytest.raises(ValueError, match="the C export has no arx model"):
        arx.c_terms(model)


def test_a_registered_kind_trains_the_specialized_inverse(arx):
    """The default `inverse_rows` / `with_input`: the model's misses with each controller's u_k in its place."""
    model = LinearArx(S_u=2.0, S_y=0.5)
    rng = np.random.default_rng(0)
    parts = {"train": 30, "val": 10, "test": 10}
    D = {p: torch.tensor(rng.normal(0, 0.3, (n, 6))) for p, n in parts.items()}
    X = {p: torch.tensor(rng.normal(0, 0.3, (n, 4))) for p, n in parts.items()}
    Y = {p: torch.tensor(rng.normal(0, 1.0, n)) for p, n in parts.items()}

    def make(g=None):
        return FuzzyController(generator=g).double()

    problem = SpecializedInverseProblem(make, (-1.0, 1.0), model, kind_of("arx"), D, X, Y, 8, seed=0)
    models = rlo.StackedModules([make(torch.Generator().manual_seed(i)) for i in range(3)])
    with torch.no_grad():
        err = problem.errors(models, D["val"], problem.rows["val"], Y["val"])
        u = models(D["val"]).numpy()  # (3, 10)
        w, b = model.lin.weight.numpy()[0], float(model.lin.bias)
        xv = X["val"].numpy()
        want = (w[0] * 2.0 * u + xv[:, 1:] @ w[1:] + b) / 0.5 - Y["val"].numpy()
    np.testing.assert_allclose(err.numpy(), want, rtol=1e-12, atol=1e-12)


def test_the_shipped_kinds_and_their_dispatch():
    """The registry names each shipped kind once, its model class by `model.kind`, with the configuration's
    side of each (`config.offline_checks.MODEL_KIND_KEYS`); an unknown name is refused with the kinds listed."""
    assert set(KINDS) == set(MODEL_KIND_KEYS) == {"network", "polynomial"}
    net, poly = NarxPlant(), PolyNarx((0,), (1,), [[0], [1]])
    assert model_kind(net) is KINDS["network"] and model_kind(poly) is KINDS["polynomial"]
    assert type(from_structure(net.structure())) is NarxPlant  # a structure without `kind`: the network
    assert from_structure(poly.structure()).structure() == poly.structure()
    with pytest.raises(ConfigError, match=r"model.kind must be one of \('polynomial', 'network'\) \(got 'arx'\)"):
        kind_of("arx")
    with pytest.raises(ValueError, match="unknown plant model kind 'arx'"):
        from_structure({"kind": "arx"})
