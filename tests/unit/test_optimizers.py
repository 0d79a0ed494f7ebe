"""`optimizers`: Adam equals torch.optim.Adam bit for bit; L-BFGS-B finds a box-constrained quadratic's
minimum and starts again after a run that stopped early; RLO runs without importing `torch._dynamo`."""

import subprocess
import sys

import pytest
import torch

from narmax_ctrl.optimizers import Adam, lbfgs_b


def test_adam_takes_torch_optim_adams_steps_bit_for_bit():
    g = torch.Generator().manual_seed(3)
    start = [torch.randn(4, 3, generator=g), torch.randn(5, generator=g, dtype=torch.float64)]
    ours = [p.clone().requires_grad_(True) for p in start]
    ref = [p.clone().requires_grad_(True) for p in start]
    opt, ref_opt = Adam(ours, lr=0.05), torch.optim.Adam(ref, lr=0.05)
    sched = torch.optim.lr_scheduler.ExponentialLR(ref_opt, 0.9)
    for step in range(25):
        grads = [torch.randn(p.shape, generator=g, dtype=p.dtype) for p in start]
        opt.zero_grad()
        ref_opt.zero_grad()
        for p, q, d in zip(ours, ref, grads, strict=True):
            if step % 7 == 3 and p.dtype == torch.float64:
                continue  # a parameter without a gradient this step: neither moves it
            p.grad, q.grad = d.clone(), d.clone()
        opt.step()
        ref_opt.step()
        opt.lr *= 0.9
        sched.step()
        for p, q in zip(ours, ref, strict=True):
            assert torch.equal(p, q), step


def test_lbfgs_b_finds_the_box_constrained_minimum_and_checks_every_chunk():
    """`sum a (x - c)^2` with a diagonal Hessian: the constrained minimum is `c` clipped to the box."""
    a = torch.tensor([1.0, 3.0, 0.5, 2.0], dtype=torch.float64)
    c = torch.tensor([2.0, -1.5, 0.3, 4.0], dtype=torch.float64)
    x = torch.zeros(2, dtype=torch.float64, requires_grad=True)  # boxed in [-1, 1]
    z = torch.zeros(2, dtype=torch.float64, requires_grad=True)  # free

    def loss():
        v = torch.cat([x, z])
        return (a * (v - c) ** 2).sum()

    seen = []
    lbfgs_b([x, z], loss, max_iter=40, history=10, bounds=[(-1.0, 1.0), None], every=2,
            check=lambda value: seen.append((value, x.detach().clone())))  # fmt: skip
    assert x.detach() == pytest.approx(torch.tensor([1.0, -1.0], dtype=torch.float64), abs=1e-9)
    assert z.detach() == pytest.approx(c[2:], abs=1e-7)
    assert seen, "check ran after the chunks"
    for value, xs in seen:  # each check saw an iterate inside the box, with its loss
        assert bool((xs.abs() <= 1.0).all())
        assert value >= float(loss().detach()) - 1e-12


RLO_RUN = """
import sys, torch
from torch import nn
from narmax_ctrl import rlo

class Fit(rlo.Problem):
    X = torch.randn(64, 2, generator=torch.Generator().manual_seed(0))
    Y = X @ torch.tensor([1.0, -1.0])
    def make(self, generator):
        return nn.Linear(2, 1)
    def batches(self):
        return [(self.X, self.Y)]
    def loss(self, models, batch):
        return (models(batch[0]).squeeze(-1) - batch[1]).pow(2).mean(-1)
    def mae(self, models, part):
        return (models(self.X).squeeze(-1) - self.Y).abs().mean(-1)

for final in ("lbfgs", "adam"):
    rlo.train(Fit(), rlo.RLOSettings(particles=3, iterations=2, epochs=2, final_epochs=20, final_optimizer=final))
print("torch._dynamo" in sys.modules)
"""


def test_rlo_does_not_import_torch_dynamo(tmp_path):
    p = subprocess.run([sys.executable, "-c", RLO_RUN], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == "False"


def test_lbfgs_b_starts_again_while_a_run_that_stopped_early_still_gains(monkeypatch):
    """A run that ends before `max_iter` (SciPy's "relative reduction" stop on a float32 loss) is followed by
    another from its last iterate, with the iterations left; the restarts end when one gains nothing, and the
    parameters keep the best run's iterate."""
    from scipy.optimize import OptimizeResult

    from narmax_ctrl import optimizers

    script = [(3, 5.0), (4, 2.0), (2, 2.0)]  # (iterations, loss) of each run: the third gains nothing
    calls = []

    def fake_minimize(fun, x0, jac, method, bounds, callback, options):
        nit, value = script[len(calls)]
        calls.append((x0.copy(), options["maxiter"]))
        x = x0 + 1.0
        for _ in range(nit):
            callback(OptimizeResult(x=x, fun=value))
        return OptimizeResult(x=x, fun=value, nit=nit)

    monkeypatch.setattr(optimizers, "minimize", fake_minimize)
    p = torch.zeros(2, dtype=torch.float64, requires_grad=True)
    checks = []
    lbfgs_b([p], lambda: (p**2).sum(), max_iter=20, history=5, bounds=[None], every=1, check=checks.append)
    assert [m for _, m in calls] == [20, 17, 13]  # each run gets the iterations the ones before left
    assert [float(x[0]) for x, _ in calls] == [0.0, 1.0, 2.0]  # each starts where the one before ended
    assert p.detach().tolist() == [2.0, 2.0]  # the second run's iterate: the third did not lower the loss
    assert len(checks) == 9


def test_lbfgs_b_does_not_start_again_once_the_iterations_are_spent(monkeypatch):
    from scipy.optimize import OptimizeResult

    from narmax_ctrl import optimizers

    calls = []

    def fake_minimize(fun, x0, jac, method, bounds, callback, options):
        calls.append(options["maxiter"])
        for _ in range(options["maxiter"]):
            callback(OptimizeResult(x=x0, fun=1.0))
        return OptimizeResult(x=x0 - 1.0, fun=1.0, nit=options["maxiter"])

    monkeypatch.setattr(optimizers, "minimize", fake_minimize)
    p = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    lbfgs_b([p], lambda: p.sum(), max_iter=7, history=5, bounds=[None], every=3, check=lambda v: None)
    assert calls == [7] and p.detach().tolist() == [-1.0, -1.0, -1.0]
