"""NarxPlant (28)/(30) and FuzzyController (6a)-(8) against hand computations, autograd and finite differences."""

import numpy as np
import pytest
import torch

from narmax_ctrl.models import FuzzyController, NarxPlant
from narmax_ctrl.models.narx import simulate_parallel


def test_narx_is_the_5_8_1_network_of_the_paper():
    m = NarxPlant()
    assert sum(p.numel() for p in m.parameters()) == 5 * 8 + 8 + 8 + 1
    x = torch.randn(7, 5)
    with torch.no_grad():
        by_hand = (torch.tanh(x @ m.hidden.weight.T + m.hidden.bias) @ m.out.weight.T + m.out.bias).squeeze(-1) * 24
        assert torch.allclose(m(x), by_hand) and m(torch.randn(3, 4, 5)).shape == (3, 4)


def test_free_run_feeds_back_its_own_predictions():
    torch.manual_seed(0)
    m = NarxPlant().double()
    u = np.random.default_rng(0).uniform(-0.5, 0.5, 50)
    y0 = np.array([1.0, 2.0, 3.0])
    y = m.free_run(u, y0)
    assert y[:3] == pytest.approx(y0)
    x = torch.tensor([u[10], u[9], u[7], y[9] / 24, y[8] / 24])
    with torch.no_grad():
        assert y[10] == pytest.approx(float(m(x)), rel=1e-12)
    # the generic simulator with an ARX predictor, by hand: y_k = 0.5 y_{k-1} + u_k
    ya = simulate_parallel(lambda x: 0.5 * x[1] * 24 + x[0], u, np.zeros(1), (0,), (1,), 1.0, 1 / 24)
    assert ya[5] == pytest.approx(0.5 * ya[4] + u[5])


BAD = [({"u_lags": (0, 0)}, "u_lags"), ({"y_lags": (0,)}, "y_lags"), ({"hidden": 0}, "hidden"),
       ({"activation": "gelu"}, "activation")]  # fmt: skip


@pytest.mark.parametrize("kwargs,match", BAD)
def test_narx_rejects_bad_structure(kwargs, match):
    with pytest.raises(ValueError, match=match):
        NarxPlant(**kwargs)


def fuzzy_by_hand(c: FuzzyController, d: np.ndarray) -> float:
    """Eq. (6a) literally: products of Gaussian memberships, normalised by their sum."""
    C = c.C.detach().double().numpy()
    zbar, sig = c.centers.detach().double().numpy(), c.widths().detach().double().numpy()
    h = c.consequents.detach().double().numpy()
    z = C @ d
    w = np.prod(np.exp(-(((z[:, None] - zbar) / sig) ** 2)), axis=0)
    return float(w @ h / w.sum()) / c.S_u


def test_fuzzy_matches_eq_6a():
    c = FuzzyController(generator=torch.Generator().manual_seed(3)).double()
    d = np.random.default_rng(1).normal(0, 0.3, 6)
    with torch.no_grad():
        assert float(c(torch.tensor(d))) == pytest.approx(fuzzy_by_hand(c, d), rel=1e-12)
        assert float(c.firing(torch.tensor(d)).sum()) == pytest.approx(1.0)


def test_fuzzy_far_inputs_never_divide_zero_by_zero():
    c = FuzzyController(generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        u = c(torch.full((6,), 1e4))
    assert torch.isfinite(u) and c.u_bounds[0] <= float(u) <= c.u_bounds[1]


def test_fuzzy_gradients_against_finite_differences():
    c = FuzzyController(generator=torch.Generator().manual_seed(5)).double()
    d = torch.tensor(np.random.default_rng(2).normal(0, 0.3, (4, 6)))
    assert torch.autograd.gradcheck(lambda dd: c(dd), (d.clone().requires_grad_(True),))
    params = [c.C, c.centers, c.width_raw, c.consequents]

    def f(*ps):
        return torch.func.functional_call(
            c, dict(zip(["C", "centers", "width_raw", "consequents"], ps, strict=True)), (d,)
        )

    assert torch.autograd.gradcheck(f, tuple(p.detach().clone().requires_grad_(True) for p in params))


def test_widths_have_a_floor_and_consequents_project_into_bounds():
    c = FuzzyController(width_floor=0.1, u_bounds=(0.0, 1.0))
    with torch.no_grad():
        c.width_raw.fill_(-50.0)
        c.consequents.copy_(torch.tensor([-3.0, 0.5, 2.0, 0.2, 1.5]))
    assert c.widths().min() >= 0.1
    c.project_()
    assert c.consequents.min() >= 0.0 and c.consequents.max() <= 1.0
    with torch.no_grad():
        assert 0.0 <= float(c(torch.randn(6))) <= 1.0
