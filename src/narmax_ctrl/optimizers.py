"""The optimisers RLO runs: torch's Adam arithmetic and SciPy's L-BFGS-B, without torch.optim's classes.

Building the first torch.optim optimiser imports `torch._dynamo` (and with it torch.distributed and sympy):
1.5-2 s, about a tenth of the default offline stage, for a compiler RLO never uses. `Adam` keeps the state
of `torch.optim.Adam` and calls the same functional update (`torch.optim.adam.adam`), so its steps are
those of `torch.optim.Adam` bit for bit (tests/unit/test_optimizers.py); `lbfgs_b` runs
`scipy.optimize.minimize(method="L-BFGS-B")` on the parameters as one vector, its gradient from autograd.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

import numpy as np
import torch
from scipy.optimize import OptimizeResult, minimize
from torch.optim.adam import adam


class Adam:
    """`torch.optim.Adam(params, lr)` with its other defaults (betas 0.9, 0.999, eps 1e-8, no weight decay):
    `zero_grad` and `step`; `lr` may change between steps (a schedule)."""

    BETAS, EPS = (0.9, 0.999), 1e-8

    def __init__(self, params: Iterable[torch.Tensor], lr: float) -> None:
        self.params, self.lr = list(params), lr
        self.state: dict[int, tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = {}

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self) -> None:
        """One Adam step of the parameters that have a gradient (their moments started at zero on the first)."""
        active = [(i, p) for i, p in enumerate(self.params) if p.grad is not None]
        for i, p in active:
            if i not in self.state:  # as torch.optim.Adam: the step count a CPU scalar of the default dtype
                step = torch.tensor(0.0, dtype=torch.float64 if torch.get_default_dtype() == torch.float64
                                    else torch.float32)  # fmt: skip
                zeros = torch.zeros_like(p, memory_format=torch.preserve_format)
                self.state[i] = (step, zeros, zeros.clone())
        steps, m1, m2 = ([self.state[i][j] for i, _ in active] for j in range(3))
        adam([p for _, p in active], [p.grad for _, p in active], m1, m2, [], steps, amsgrad=False,
             has_complex=any(torch.is_complex(p) for _, p in active), beta1=self.BETAS[0], beta2=self.BETAS[1],
             lr=self.lr, weight_decay=0.0, eps=self.EPS, maximize=False)  # fmt: skip


def lbfgs_b(params: list[torch.Tensor], loss: Callable[[], torch.Tensor], max_iter: int, history: int,
            bounds: list[tuple[float, float] | None], every: int, check: Callable[[float], None]) -> None:  # fmt: skip
    """Minimise `loss()` over `params` (changed in place) by at most `max_iter` L-BFGS-B iterations keeping
    `history` correction pairs, every element of `params[i]` inside the box `bounds[i]` (None: free);
    `check(loss)` after every `every` iterations with `params` at the iterate. `params` end at the last
    iterate of the last run that lowered the loss."""
    sizes = [p.numel() for p in params]

    def load(x: np.ndarray) -> None:
        with torch.no_grad():
            for p, chunk in zip(params, np.split(x, np.cumsum(sizes)[:-1]), strict=True):
                p.copy_(torch.from_numpy(chunk).reshape(p.shape))

    def value_and_grad(x: np.ndarray) -> tuple[float, np.ndarray]:
        load(x)
        value = loss()
        grads = torch.autograd.grad(value, params, allow_unused=True)
        flat = [torch.zeros(n, dtype=p.dtype) if g is None else g.reshape(-1)
                for g, p, n in zip(grads, params, sizes, strict=True)]  # fmt: skip
        return float(value.detach()), torch.cat(flat).double().numpy()

    done = 0

    def callback(intermediate_result: OptimizeResult) -> None:
        nonlocal done
        done += 1
        if done % every == 0:
            load(intermediate_result.x)
            check(float(intermediate_result.fun))

    x = torch.cat([p.detach().reshape(-1) for p in params]).double().numpy()
    box = [b or (None, None) for b, n in zip(bounds, sizes, strict=True) for _ in range(n)]
    f = math.inf
    # a float32 loss can leave the line search without a decrease long before `max_iter`: L-BFGS-B then stops
    # ("relative reduction of f"); it starts again from its last iterate with a fresh history while that gains
    while done < max_iter:
        res = minimize(value_and_grad, x, jac=True, method="L-BFGS-B", bounds=box, callback=callback,
                       options={"maxiter": max_iter - done, "maxcor": history, "ftol": 0.0, "gtol": 0.0})  # fmt: skip
        if res.nit == 0 or not res.fun < f:
            break
        x, f = res.x, float(res.fun)
    load(x)
