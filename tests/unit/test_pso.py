"""PSO, eqs. (32)-(33): known minima with the constriction form, boundedness of the paper's form."""

import pytest
import torch

from narmax_ctrl.pso import PSOSettings, Swarm, minimise


def sphere(x):
    return (x**2).sum(-1)


def rosenbrock(x):
    return (100 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1 - x[:, :-1]) ** 2).sum(-1)


@pytest.mark.parametrize("f,dim,x_star,tol", [(sphere, 5, 0.0, 1e-4), (rosenbrock, 2, 1.0, 1e-2)])
def test_constriction_finds_known_minima(f, dim, x_star, tol):
    g = torch.Generator().manual_seed(0)
    x0 = torch.rand(40, dim, generator=g, dtype=torch.float64) * 4 - 2
    s = PSOSettings.variant("constriction", v_max=2.0)
    assert (s.inertia, s.c1, s.c2, s.per_dimension) == (0.7298, 1.49618, 1.49618, True)
    x, cost = minimise(f, x0, s, iterations=300, generator=g)
    assert cost < tol**2 * 10
    assert x == pytest.approx(torch.full((dim,), x_star, dtype=torch.float64), abs=tol * 10)


def test_paper_variant_stays_bounded_with_its_clamp():
    """w = 1, c = 1: velocities never exceed v_max, so positions move at most v_max per step."""
    g = torch.Generator().manual_seed(1)
    s = PSOSettings.variant("paper", v_max=0.3)
    swarm = Swarm(torch.rand(20, 4, generator=g) * 2 - 1, s, generator=g)
    for _ in range(200):
        before = swarm.x.clone()
        swarm.tell(-sphere(swarm.x))
        swarm.step()
        assert swarm.v.abs().max() <= 0.3 + 1e-7
        assert (swarm.x - before).abs().max() <= 0.3 + 1e-6
    assert torch.isfinite(swarm.x).all() and swarm.gbest_f > -0.5


def test_bests_follow_the_fitness():
    swarm = Swarm(torch.zeros(3, 2), PSOSettings())
    swarm.tell(torch.tensor([1.0, 5.0, 2.0]))
    assert swarm.gbest_i == 1 and swarm.gbest_f == 5.0
    swarm.x = torch.ones(3, 2)
    improved = swarm.tell(torch.tensor([0.5, 4.0, 3.0]))
    assert improved.tolist() == [False, False, True]
    assert swarm.pbest_x[2].tolist() == [1.0, 1.0] and swarm.pbest_x[1].tolist() == [0.0, 0.0]


def test_invalid_settings():
    with pytest.raises(ValueError, match="variant"):
        PSOSettings.variant("swarmy")
    with pytest.raises(ValueError, match="v_max"):
        Swarm(torch.zeros(2, 2), PSOSettings(v_max=0.0))
