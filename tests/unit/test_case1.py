"""Case 1, eq. (38): the law by hand, the rule blend, and the sampled-loop stability it implies."""

import pytest

from narmax_ctrl.analysis import case1_radius
from narmax_ctrl.controllers import Observation, TSFuzzyIntegral
from narmax_ctrl.plants import BuckConverter


def obs(k, r_prev, y_prev, x):
    return Observation(k=k, t=k * 1e-4, r=0.0, r_prev=r_prev, y_prev=y_prev, x=x, u_prev=0.0)


def test_law_by_hand():
    """u = -0.0476 i_L - 0.9348 v_C + 426.4969 * sum(e Ts), e the latest measured error."""
    c = TSFuzzyIntegral(1e-4)
    steps = [(1.0, 0.2, (0.5, 0.3)), (2.0, 0.5, (1.0, 0.6)), (3.0, 2.5, (2.0, 1.5))]
    integral = 0.0
    for k, (r_prev, y_prev, x) in enumerate(steps):
        integral += (r_prev - y_prev) * 1e-4
        expected = -0.0476 * x[0] - 0.9348 * x[1] + 426.4969 * integral
        assert c.step(obs(k, r_prev, y_prev, x)) == pytest.approx(expected, rel=1e-14)
    c.reset()
    assert c.integral == 0.0


def test_rules_blend_by_membership():
    K1 = ((1.0, 0.0), (0.0, 1.0))
    c = TSFuzzyIntegral(1e-4, K1=K1, K2=(0.0, 0.0), premise="v_C", premise_lo=0.0, premise_hi=10.0)
    h1, h2 = c.memberships(2.5)
    assert (h1, h2) == pytest.approx((0.75, 0.25)) and h1 + h2 == 1.0
    assert c.step(obs(0, 0.0, 0.0, (4.0, 2.5))) == pytest.approx(-(0.75 * 4.0 + 0.25 * 2.5))
    assert c.memberships(-5.0) == (1.0, 0.0) and c.memberships(50.0) == (0.0, 1.0)


@pytest.mark.parametrize("kwargs,match", [({"K2": (1.0,)}, "K2"), ({"premise": "i_C"}, "premise"), ({"Ts": -1}, "Ts")])
def test_invalid(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TSFuzzyIntegral(**({"Ts": 1e-4} | kwargs))


def sampled_loop_radius(Ts: float) -> float:
    return case1_radius(BuckConverter(uncertainty=False, delay=False), Ts)


def test_printed_gains_are_unstable_at_paper_period():
    """The state feedback moves the LC mode above Nyquist at 1e-4 (radius about 5); 1e-5 is stable."""
    assert sampled_loop_radius(1e-4) > 3.0
    assert sampled_loop_radius(1e-5) < 1.0
    assert sampled_loop_radius(2.0e-5) < 1.0 < sampled_loop_radius(3.2e-5)
