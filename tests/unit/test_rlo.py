"""RLO: the stacked swarm trains each particle exactly as alone; fitness; the modes; the batched free run."""

import numpy as np
import pytest
import torch
from torch import nn

from narmax_ctrl import rlo
from narmax_ctrl.models import NarxPlant
from narmax_ctrl.models.narx import free_run_stacked, simulate_parallel


class LinearFit(rlo.Problem):
    """Fit y = X w + b; with a fixed batch order every particle's path is deterministic."""

    def __init__(self, n=256, batch=32):
        g = torch.Generator().manual_seed(0)
        self.X = torch.randn(n, 3, generator=g, dtype=torch.float64)
        self.Y = self.X @ torch.tensor([1.0, -2.0, 0.5], dtype=torch.float64) + 0.3
        self.batch = batch

    def make(self, generator):
        m = nn.Linear(3, 1).double()
        with torch.no_grad():
            for p in m.parameters():
                p.copy_(torch.randn(p.shape, generator=generator, dtype=torch.float64))
        return m

    def batches(self):
        return [(self.X[i : i + self.batch], self.Y[i : i + self.batch]) for i in range(0, len(self.X), self.batch)]

    def loss(self, models, batch):
        x, y = batch
        return (models(x).squeeze(-1) - y).pow(2).mean(-1)

    def mae(self, models, part):
        return (models(self.X).squeeze(-1) - self.Y).abs().mean(-1)


def train_alone(problem, module, epochs, lr):
    opt = torch.optim.Adam(module.parameters(), lr=lr)
    for _ in range(epochs):
        for x, y in problem.batches():
            opt.zero_grad()
            (module(x).squeeze(-1) - y).pow(2).mean().backward()
            opt.step()
    return module


def test_stacked_swarm_equals_each_particle_trained_alone():
    problem = LinearFit()
    g = torch.Generator().manual_seed(7)
    modules = [problem.make(g) for _ in range(5)]
    stacked = rlo.StackedModules(modules)
    opt = torch.optim.Adam(stacked.params.values(), lr=0.05)
    for _ in range(3):
        rlo._epoch(problem, stacked, opt)
    for i, m in enumerate(modules):
        alone = train_alone(problem, m, 3, 0.05)
        flat = torch.cat([p.detach().reshape(-1) for p in alone.parameters()])
        assert stacked.flat()[i] == pytest.approx(flat, abs=1e-12)


def test_fitness_formula():
    f = rlo.fitness(torch.tensor([0.1]), torch.tensor([0.3]), rho=0.25)
    assert float(f) == pytest.approx(1 / (0.25 * 0.1 + 0.75 * 0.3 + 0.01))


@pytest.mark.parametrize("mode", rlo.MODES)
def test_every_mode_converges_on_a_convex_problem(mode):
    s = rlo.RLOSettings(particles=6, iterations=4, epochs=3, lr=0.05, mode=mode, final_epochs=40)
    res = rlo.train(LinearFit(), s)
    w = res.model.weight.detach().reshape(-1)
    assert w == pytest.approx(torch.tensor([1.0, -2.0, 0.5], dtype=torch.float64), abs=1e-6)
    assert res.fitness > 90  # Xi ~ 0: fitness -> 1 / 0.01
    best = [h["best_fitness"] for h in res.history]
    assert best == sorted(best) and len(best) == 4


def test_settings_are_checked():
    with pytest.raises(ValueError, match="rho"):
        rlo.RLOSettings(rho=1.5).check()
    with pytest.raises(ValueError, match="mode"):
        rlo.RLOSettings(mode="darwinian").check()


def test_batched_free_run_matches_each_model():
    torch.manual_seed(0)
    models = [NarxPlant().double() for _ in range(3)]
    stacked = rlo.StackedModules(models)
    u = np.random.default_rng(0).uniform(-0.4, 0.4, 200)
    y = np.random.default_rng(1).normal(0, 5, 200)
    m0 = models[0]
    batched = free_run_stacked(stacked.params, u, y, m0.u_lags, m0.y_lags, m0.S_u, m0.S_y, m0.activation)
    for i, m in enumerate(models):
        # the reference: the module's own torch forward pass, fed back one step at a time
        with torch.no_grad():
            ref = simulate_parallel(lambda x, m=m: float(m(torch.as_tensor(x))), u, y[:3], m.u_lags, m.y_lags,
                                    m.S_u, m.S_y)  # fmt: skip
        assert batched[i] == pytest.approx(ref[3:], rel=1e-10, abs=1e-9)
        assert m.free_run(u, y[:3]) == pytest.approx(ref, rel=1e-10, abs=1e-9)


@pytest.mark.parametrize("threads", [1, 2])
def test_a_modules_own_stacked_forward_gives_the_numbers_of_vmap(threads):
    """`StackedModules` calls `FuzzyController.stacked` instead of `vmap`: its outputs and the gradients of a
    loss through them equal, to the last bit, those of `vmap` over `functional_call` of `forward` (mini-batch,
    full-batch and one-model sizes, extra leading dimensions)."""
    from torch.func import functional_call, vmap

    from narmax_ctrl.models import FuzzyController

    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        for H, shape in ((20, (256,)), (20, (4000,)), (1, (15000,)), (3, (7, 5))):
            g = torch.Generator().manual_seed(H)
            models = rlo.StackedModules([FuzzyController(generator=g) for _ in range(H)])
            d = torch.randn(*shape, models.template.dim, generator=g)
            got = models(d)
            base = models.base
            want = vmap(lambda p, a, base=base: functional_call(base, p, (a,)), in_dims=(0, None))(models.params, d)
            assert got.shape == (H, *shape) and torch.equal(got, want)
            params = list(models.params.values())
            target = torch.rand(H, *shape, generator=g)
            grads = torch.autograd.grad((got - target).pow(2).mean(), params)
            ref = torch.autograd.grad((want - target).pow(2).mean(), params)
            assert all(torch.equal(a, b) for a, b in zip(grads, ref, strict=True))
    finally:
        torch.set_num_threads(before)
