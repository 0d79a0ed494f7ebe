"""Pieces of the offline pipeline against independent computations."""

import numpy as np
import pytest
import torch

from narmax_ctrl import data
from narmax_ctrl.config import DataCfg, ModelCfg
from narmax_ctrl.models import FuzzyController, NarxPlant
from narmax_ctrl.models.kinds import kind_of
from narmax_ctrl.offline import LinearARX, OfflineSettings, inverse_structure
from narmax_ctrl.offline.evaluation import free_run_rows, segments
from narmax_ctrl.offline.identification import record_data
from narmax_ctrl.records import Record


def test_inverse_structure_by_finite_differences():
    torch.manual_seed(0)
    ctrl = FuzzyController(generator=torch.Generator().manual_seed(1)).double()
    model = NarxPlant().double()
    D = torch.tensor(np.random.default_rng(0).normal(0, 0.3, (9, 6)))
    X = torch.tensor(np.random.default_rng(1).normal(0, 0.3, (9, 5)))
    s = inverse_structure(ctrl, model, D, X)
    h = 1e-6

    def fd(f, A, j):
        E = torch.zeros_like(A)
        E[:, j] = h
        with torch.no_grad():
            return (f(A + E) - f(A - E)) / (2 * h)

    du_dy = fd(ctrl, D, 0) / 24  # d/d(S_y y_k) * S_y
    S = sum(fd(ctrl, D, j) for j in (3, 4, 5))
    b0 = fd(model, X, 0)
    assert s["du_dy"] == pytest.approx(float(du_dy.median()), rel=1e-6)
    assert s["sum_past_u_sensitivity"] == pytest.approx(float(S.median()), rel=1e-6, abs=1e-9)
    assert s["b0"] == pytest.approx(float(b0.median()), rel=1e-6)
    assert s["inverse_gain_ratio"] == pytest.approx(s["du_dy"] * s["b0"])
    assert s["accepted"] == (s["sum_past_u_sensitivity"] < 1 and 0.5 <= s["inverse_gain_ratio"] <= 2)


def test_arx_recovers_a_linear_system_exactly():
    """Data from y_k = 1.3 y_{k-1} - 0.5 y_{k-2} + 2 u_k + 0.4 u_{k-1} - 0.1 u_{k-3} + 0.2."""
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, 400)
    y = np.zeros(400)
    for k in range(3, 400):
        y[k] = 1.3 * y[k - 1] - 0.5 * y[k - 2] + 2 * u[k] + 0.4 * u[k - 1] - 0.1 * u[k - 3] + 0.2
    k = np.arange(3, 400)
    X = np.stack([u[k], u[k - 1], u[k - 3], y[k - 1] / 24, y[k - 2] / 24], 1)
    arx = LinearARX(X, y[k], NarxPlant())
    assert arx.theta == pytest.approx([2.0, 0.4, -0.1, 1.3 * 24, -0.5 * 24, 0.2], abs=1e-9)
    assert arx.free_run(u[200:], y[200:203]) == pytest.approx(y[200:], abs=1e-8)


def test_records_are_never_joined_across_a_break():
    """Two records one after the other: every regressor row is one of its own record's, and the free run over
    the rows restarts at the break, equal to each record's own free run."""
    rng = np.random.default_rng(0)
    recs = [Record(rng.uniform(0, 1, n), rng.normal(5, 1, n), 1e-3, f"r{i}") for i, n in enumerate((120, 90))]
    s = OfflineSettings(model=ModelCfg(kind="network", S_u=1.0, S_y=0.1))
    d = record_data(recs, s)
    m = d.lags.max_lag
    own = [data.regressors(r.u, r.y, d.lags, 1.0, 0.1)[0] for r in recs]
    assert np.array_equal(d.X, np.vstack(own)) and d.X.shape[0] == 120 + 90 - 2 * m
    assert segments(d.k, m) == [(0, 120), (120, 210)]
    torch.manual_seed(0)
    model = NarxPlant(S_y=0.1).double()
    expect = np.concatenate([model.free_run(r.u, r.y[:m])[m:] for r in recs])
    assert free_run_rows(model, d.u, d.y, d.k) == pytest.approx(expect, rel=1e-12)


def test_despike_cleans_the_fitted_parts_and_leaves_the_test_part_as_measured():
    """Spikes in the first record (training rows) and in the second one's test rows: `data.despike` replaces
    the first (in the samples and in every regressor row that holds it) and keeps the second, with the
    samples the test part's first row looks back at."""
    rng = np.random.default_rng(1)
    recs = [Record(rng.uniform(0, 1, n), np.sin(np.arange(n) / 9.0), 1e-3, f"r{i}") for i, n in enumerate((150, 150))]
    spikes = {0: [20, 100], 1: [149 - 30, 149 - 5]}  # record 1's last rows are the test part
    for i, ks in spikes.items():
        recs[i].y.flags.writeable = True
        recs[i].y[ks] += 3.0
    model = ModelCfg(kind="network", S_u=1.0, S_y=1.0)
    plain = record_data(recs, OfflineSettings(model=model))
    d = record_data(recs, OfflineSettings(model=model, data=DataCfg(despike=1.0)))
    m, first_test = d.lags.max_lag, int(d.k[d.parts["test"].start])
    assert d.despiked == {"r0": [20, 100]} and first_test - m > 150  # the test part lies in record 1
    changed = np.flatnonzero(d.y != plain.y)
    assert changed.tolist() == [20, 100]
    assert d.y[20] == pytest.approx(np.sin(20 / 9.0), abs=0.12)  # the median of the spike and its neighbours
    assert np.array_equal(d.y[first_test - m :], plain.y[first_test - m :])  # the test part as measured
    assert np.array_equal(d.X, np.vstack([data.regressors(r.u, y, d.lags, 1.0, 1.0)[0]
                                          for r, y in zip(recs, (d.y[:150], d.y[150:]), strict=True)]))  # fmt: skip
    assert np.array_equal(d.X[d.parts["test"]], plain.X[d.parts["test"]])


@pytest.mark.parametrize(
    ("ratios", "radii", "kept", "n_trained"),
    [
        ([1.0], None, 0, 1),  # accepted at once: one training
        ([0.2, 0.9, 1.0], None, 1, 2),  # the first accepted ends the retries
        ([0.2, 0.3, 4.0], None, 1, 3),  # none accepted: the nearest (|log 0.3| < |log 4| < |log 0.2|)
        ([-0.1, 0.05, 0.0], None, 1, 3),  # a wrong sign is never nearer than a right one
        ([1.0, 0.6, 1.0], [0.99, 0.95, 0.9], 1, 2),  # a poorly damped loop fails the check
        ([1.0, 0.9, 1.0], [0.99, 0.98, 0.975], 2, 3),  # none damped: the nearest to the bound
        ([1.0, 0.3, 1.0], [0.98, 0.9, 0.99], 0, 3),  # the gain within its band weighs before the loop
    ],
)
def test_controller_retries_keep_the_first_accepted_or_the_nearest(monkeypatch, ratios, radii, kept, n_trained):
    """`train_controller` with scripted trainings: each attempt a new seed (the first the configured one),
    every attempt's check recorded, the kept controller the one the rule names (with `radii`, the loop
    check on at a bound of 0.97)."""
    from narmax_ctrl import rlo
    from narmax_ctrl.offline import inverse
    from narmax_ctrl.offline.loop import LoopCheck

    seeds: list[int] = []
    trained: list[rlo.RLOResult] = []

    def train(problem, settings, progress, name):
        seeds.append(settings.seed)
        trained.append(rlo.RLOResult(torch.nn.Linear(1, 1), 1.0, [], [], 0.5))
        return trained[-1]

    def structure(ctrl, model, D, X, loop):
        ratio, radius = ratios[len(seeds) - 1], radii[len(seeds) - 1] if radii else None
        damped = radius is None or radius < loop.max_radius
        return {"sum_past_u_sensitivity": 0.1, "du_dy": ratio, "b0": 1.0, "inverse_gain_ratio": ratio,
                "loop_radius": radius, "accepted": 0.5 <= ratio <= 2.0 and damped}  # fmt: skip

    monkeypatch.setattr(inverse.rlo, "train", train)
    monkeypatch.setattr(inverse, "inverse_structure", structure)
    loop = LoopCheck(torch.zeros(0), torch.zeros(0), 1.0, 0.97) if radii else None
    res, chosen, attempts = inverse.train_controller(None, rlo.RLOSettings(seed=7), 2, False, None, None, None, None,
                                                   loop)  # fmt: skip
    assert len(attempts) == n_trained and seeds[0] == 7 and len(set(seeds)) == n_trained
    assert [a["inverse_gain_ratio"] for a in attempts] == ratios[:n_trained]
    assert res is trained[kept] and chosen["seed"] == seeds[kept]
    assert chosen == {k: v for k, v in attempts[kept].items() if k != "fit_s"}


def test_specialized_inverse_on_the_polynomial_matches_the_model_route():
    """The polynomial's coefficients in u_k (`SpecializedInverseProblem`) give the model's own misses and
    gradients, and its batches are `data.make_loader`'s shuffled rows."""
    from narmax_ctrl import rlo
    from narmax_ctrl.models import PolyNarx
    from narmax_ctrl.offline.problems import SpecializedInverseProblem

    rng = np.random.default_rng(0)
    model = PolyNarx((0, 1), (1, 2), [[], [0], [0, 0], [0, 2], [1, 3], [2]], S_u=1.0, S_y=1 / 24)
    with torch.no_grad():
        model.theta.copy_(torch.tensor(rng.normal(size=len(model.terms))))
    parts = {p: n for p, n in (("train", 50), ("val", 20), ("test", 20))}
    D = {p: torch.tensor(rng.normal(0, 0.3, (n, 6))) for p, n in parts.items()}
    X = {p: torch.tensor(rng.normal(0, 0.3, (n, 4))) for p, n in parts.items()}
    Y = {p: torch.tensor(rng.normal(0, 3.0, n)) for p, n in parts.items()}

    def make(g=None):
        return FuzzyController(generator=g).double()

    problem = SpecializedInverseProblem(make, (-1.0, 1.0), model, kind_of(model.kind), D, X, Y, 16, seed=3)
    models = rlo.StackedModules([make(torch.Generator().manual_seed(i)) for i in range(3)])
    err = problem.errors(models, D["val"], problem.rows["val"], Y["val"])
    x = X["val"].expand(3, -1, -1).clone()
    x[..., 0] = models(D["val"]) * model.S_u
    err_ref = model(x) - Y["val"]
    np.testing.assert_allclose(err.detach().numpy(), err_ref.detach().numpy(), rtol=1e-10, atol=1e-10)
    params = list(models.params.values())
    grads = torch.autograd.grad(err.pow(2).sum(), params)
    for g, g_ref in zip(grads, torch.autograd.grad(err_ref.pow(2).sum(), params), strict=True):
        np.testing.assert_allclose(g.numpy(), g_ref.numpy(), rtol=1e-9, atol=1e-9)
    ref = data.make_loader(D["train"], Y["train"], 16, seed=3, dtype=torch.float64)
    for (d, _, y), (d_ref, y_ref) in zip(problem.batches(), ref, strict=True):
        assert torch.equal(d, d_ref) and torch.equal(y, y_ref)


@pytest.mark.parametrize(
    ("accepted", "fallback", "trainings", "kept"),
    [
        ([True], "direct", ["specialized"], 0),  # accepted: no fallback
        ([False, True], "direct", ["specialized", "direct"], 1),  # the fallback passes: kept
        ([False, False], "direct", ["specialized", "direct"], 0),  # neither passes: the first method's stays
        ([False], None, ["specialized"], 0),  # no fallback configured
        ([False], "specialized", ["specialized"], 0),  # the fallback is the method that failed: not tried again
    ],
)
def test_fit_controller_falls_back_only_when_the_training_fails_and_keeps_it_only_if_it_passes(
    monkeypatch, accepted, fallback, trainings, kept
):
    """`inverse.fit_controller` with scripted trainings (`train_controller` two attempts each): the methods
    trained in order, every attempt labelled with its method, the kept result and its method the rule names,
    the plant model's gradients on again, and the kept controller's outputs on the test part's data vectors."""
    import dataclasses

    from narmax_ctrl import rlo
    from narmax_ctrl.offline import inverse

    D_test, k_test = torch.tensor([[1.0], [2.0], [3.0]], dtype=torch.float64), np.arange(3)
    u_test = np.array([0.5, 1.0, 2.0])
    methods: list[str] = []
    results: list[rlo.RLOResult] = []

    def problem(s, d, model, training=None):
        methods.append(training or s.controller.training)
        return methods[-1], (D_test, u_test, k_test), (None, None)

    def train(problem, ctrl_rlo, retries, progress, model, D, X, interrupted, loop):
        assert loop is None and D is D_test and X == "X_test" and retries == 1
        ctrl = torch.nn.Sequential(torch.nn.Linear(1, 1), torch.nn.Flatten(0)).double()  # u = w d + b, one per row
        with torch.no_grad():
            ctrl[0].weight.fill_(len(results) + 2.0), ctrl[0].bias.fill_(0.5)
        results.append(rlo.RLOResult(ctrl, 1.0, [], [], 0.25))
        structure = {"accepted": accepted[len(results) - 1], "method": problem}
        return results[-1], structure, [{"fit_s": 0.25, "seed": 1}, {"fit_s": 0.5, "seed": 2}]

    monkeypatch.setattr(inverse, "inverse_problem", problem)
    monkeypatch.setattr(inverse, "train_controller", train)
    base = OfflineSettings()
    s = dataclasses.replace(base, controller=dataclasses.replace(base.controller, fallback=fallback, retries=1,
                                                                 max_loop_radius=None))  # fmt: skip
    model = torch.nn.Linear(2, 1).requires_grad_(False)
    fit = inverse.fit_controller(s, type("D", (), {"Xs": {"test": "X_test"}})(), model, None, 1e-4, None)
    assert methods == trainings and fit.result is results[kept] and fit.training == trainings[kept]
    assert fit.structure["method"] == trainings[kept]
    assert [a["training"] for a in fit.attempts] == [m for m in trainings for _ in range(2)]
    assert all(p.requires_grad for p in model.parameters())
    u_kept = (kept + 2.0) * np.array([1.0, 2.0, 3.0]) + 0.5
    np.testing.assert_array_equal(fit.u_fit, u_kept)
    m = fit.public()
    assert m["controller_training"] == trainings[kept] and m["controller_fit_s"] == 0.75 * len(trainings)
    assert m["controller_fit_rmse"] == pytest.approx(np.sqrt(np.mean((u_kept - u_test) ** 2)))


def test_standardization_folds_into_the_same_controller_on_unscaled_vectors():
    """A controller trained on standardised data vectors, folded (`Standardization.fold`), gives the outputs and
    firing strengths it gave on the scaled vectors, now on the unscaled ones; a constant entry is left unscaled."""
    from narmax_ctrl.offline.problems import Standardization

    rng = np.random.default_rng(5)
    D = np.column_stack([rng.normal(0.4, 0.01, (200, 5)), np.full(200, 0.3)])  # nearly together; one constant
    D[:, :3] += rng.normal(0.0, 0.2, (200, 1))
    scaling = Standardization(D[:120])
    assert scaling.std[-1] == 1.0 and np.allclose(scaling.apply(D[:120])[:, :-1].std(0), 1.0)
    ctrl = FuzzyController(generator=torch.Generator().manual_seed(2)).double()
    Dt, Ds = torch.tensor(D), torch.tensor(scaling.apply(D))
    with torch.no_grad():
        u_scaled, phi_scaled = ctrl(Ds), ctrl.firing(Ds)
        folded = scaling.fold(ctrl)
        assert folded is ctrl
        np.testing.assert_allclose(ctrl(Dt).numpy(), u_scaled.numpy(), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(ctrl.firing(Dt).numpy(), phi_scaled.numpy(), rtol=1e-9, atol=1e-12)


def test_rlo_hands_back_the_model_its_problem_finishes():
    """`rlo.train` returns `Problem.finish(model)`: an inverse problem with a standardisation, the controller on
    unscaled vectors (the problem's own data scaled, the test's not)."""
    from narmax_ctrl import rlo
    from narmax_ctrl.offline.problems import DirectInverseProblem, Standardization

    rng = np.random.default_rng(1)
    D = rng.normal(0.2, 0.05, (96, 6))
    U = np.tanh(8 * (D[:, 0] - D[:, 1]))
    scaling = Standardization(D[:64])
    Dn = {p: torch.tensor(scaling.apply(D[sl]), dtype=torch.float32)
          for p, sl in (("train", slice(0, 64)), ("val", slice(64, 80)), ("test", slice(80, 96)))}  # fmt: skip
    Us = {p: torch.tensor(U[sl], dtype=torch.float32) for p, sl in (("train", slice(0, 64)), ("val", slice(64, 80)))}

    def make(g=None):
        return FuzzyController(generator=g)

    problem = DirectInverseProblem(make, (-1.0, 1.0), Dn, Us, [(Dn["train"], Us["train"])])
    problem.standardization = scaling
    seen = []
    problem.finish = lambda m, f=problem.finish: seen.append(m(Dn["val"]).detach().clone()) or f(m)
    res = rlo.train(problem, rlo.RLOSettings(particles=3, iterations=2, epochs=2, final_epochs=10))
    with torch.no_grad():
        u_raw = res.model(torch.tensor(D[64:80], dtype=torch.float32))
    assert len(seen) == 1 and torch.allclose(u_raw, seen[0], atol=1e-5)
