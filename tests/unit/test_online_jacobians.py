"""Case 3's closed-form Jacobians and carried sensitivities against torch.autograd (float64, 1e-10)."""

import numpy as np
import pytest
import torch

from narmax_ctrl.closed_loop import TimeGrid, run
from narmax_ctrl.models import FuzzyController, NarxPlant
from narmax_ctrl.online import AdaptivePredictive, Case3Settings, FuzzyJacobian, NarxJacobian
from narmax_ctrl.plants import BuckConverter
from narmax_ctrl.signals import Sine


def flat_grad(out, module):
    grads = torch.autograd.grad(out, list(module.parameters()), retain_graph=True)
    return torch.cat([g.reshape(-1) for g in grads]).numpy()


def test_narx_jacobian_matches_autograd():
    torch.manual_seed(0)
    m = NarxPlant().double()
    J = NarxJacobian(m)
    x = np.random.default_rng(0).normal(0, 0.5, 5)
    xt = torch.tensor(x, requires_grad=True)
    y = m(xt)
    gx = torch.autograd.grad(y, xt, retain_graph=True)[0].numpy()
    yhat, jx, jth = J.grads(x)
    assert yhat == pytest.approx(y.item(), rel=1e-13) and J(x) == pytest.approx(y.item(), rel=1e-13)
    assert np.max(np.abs(jx - gx)) < 1e-10 and np.max(np.abs(jth - flat_grad(y, m))) < 1e-10
    assert J.value_and_gain(x, 0) == pytest.approx((y.item(), gx[0]), rel=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fuzzy_jacobian_matches_autograd(seed):
    c = FuzzyController(generator=torch.Generator().manual_seed(seed)).double()
    J = FuzzyJacobian(c)
    d = np.random.default_rng(seed).normal(0, 0.4, 6)
    dt = torch.tensor(d, requires_grad=True)
    u = c(dt)
    gd = torch.autograd.grad(u, dt, retain_graph=True)[0].numpy()
    uu, jd, jth = J.grads(d)
    assert uu == pytest.approx(u.item(), rel=1e-13)
    assert np.max(np.abs(jd - gd)) < 1e-10 and np.max(np.abs(jth - flat_grad(u, c))) < 1e-10


def test_carried_sensitivities_equal_autograd_through_the_unrolled_recurrence():
    """Weights frozen: d yhat_N / d W_P (34) and d yhat_N / d W_C (35)-(36) after N steps, exactly."""
    torch.manual_seed(3)
    model = NarxPlant().double()
    with torch.no_grad():  # a stable, plausible model: y_k ~ 1.3 y_{k-1} - 0.6 y_{k-2} + 8 u_k + ...
        model.hidden.weight.mul_(0.3)
    ctrl = FuzzyController(generator=torch.Generator().manual_seed(4)).double()
    s = Case3Settings.paper(adapt_model=False, adapt_controller=False, model_switch=False, b0_guard=False)
    Ts, N = 1e-4, 150
    c3 = AdaptivePredictive(Ts, model, ctrl, s, (-1.0, 1.0), rmse_one_step=0.1, b0_offline=10.0)
    grid = TimeGrid(Ts, Ts, N * Ts)
    traj = run(BuckConverter(Ts), c3, Sine(), grid, -1.0, 1.0, 1e3)
    names = c3.signal_names
    sw, uX = traj.signals[:, names.index("s")], traj.signals[:, names.index("u_X")]
    assert np.all(np.abs(traj.u) < 1.0)  # no saturation in this window

    # replay the same recurrence with autograd
    y_meas = np.concatenate(([0.0], traj.y))  # y_{k-1} seen at step k
    r = Sine()(np.arange(N + 1) * Ts)  # r(t_k)
    S_y, S_u = 1 / 24, 1.0
    u_hist = [torch.zeros((), dtype=torch.float64)] * 3
    r_hist = [0.0, 0.0]
    yh = [torch.zeros((), dtype=torch.float64)] * 2
    for k in range(N):
        r_k = r[k + 1]
        d = torch.stack(
            [torch.tensor(S_y * v, dtype=torch.float64) for v in (r_k, *r_hist)] + [S_u * u for u in u_hist]
        )
        u = ctrl(d) + float(sw[k]) * float(uX[k])
        x = torch.stack([S_u * u, S_u * u_hist[0], S_u * u_hist[2], S_y * yh[0], S_y * yh[1]])
        y_k = model(x)
        u_hist = [u, *u_hist[:2]]
        r_hist = [r_k, r_hist[0]]
        yh = [y_k, yh[0]]
    assert y_k.item() == pytest.approx(traj.signals[-1, names.index("yhat")], rel=1e-10)
    assert y_meas.size == N + 1
    gP = flat_grad(y_k, model)
    gC = flat_grad(y_k, ctrl)
    assert np.max(np.abs(c3.GP[0] - gP)) < 1e-10 * max(1.0, np.max(np.abs(gP)))
    assert np.max(np.abs(c3.HY[0] - gC)) < 1e-10 * max(1.0, np.max(np.abs(gC)))
    assert np.max(np.abs(gC)) > 1e-3  # the check is not vacuous
