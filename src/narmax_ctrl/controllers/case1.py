"""Case 1: T-S fuzzy state feedback with an integral term, eq. (38).

    u_k = -sum_l h_l(z_k) (K1_l x_k + K2_l * I_k),   I_k = sum_{j<=k} e_j Ts,

with `e_j = r(t_j) - v_o(t_j)`, the latest measured tracking error (at step `k`
it is `r_{k-1} - y_{k-1}`). The paper's gains (from its ref. [28]) are equal
in both rules, `K1 = [0.0476, 0.9348]`, `K2 = -426.4969`, so the law reduces to
`u = -0.0476 i_L - 0.9348 v_C + 426.4969 I_k` and the memberships do not
matter; the rule structure stays so that other gains can be used.

The two memberships are complementary linear shoulders on one premise
variable `p` (a state or the measured output): `h_1 = clip((hi - p)/(hi - lo),
0, 1)`, `h_2 = 1 - h_1`.
"""

from __future__ import annotations

from collections.abc import Sequence

from .. import arguments as arg
from .base import Controller, Observation

PREMISES = ("i_L", "v_C", "y")
#: the paper's gains: K11 = K21 (state feedback), K12 = K22 (integral)
PAPER_K1 = ((0.0476, 0.9348), (0.0476, 0.9348))
PAPER_K2 = (-426.4969, -426.4969)


class TSFuzzyIntegral(Controller):
    """Two-rule Takagi-Sugeno state feedback with integral action (Case 1)."""

    signal_names = ("integral", "h1")
    reads_state = ("i_L", "v_C")

    def __init__(
        self,
        Ts: float,
        K1: Sequence[Sequence[float]] = PAPER_K1,
        K2: Sequence[float] = PAPER_K2,
        premise: str = "v_C",
        premise_lo: float = -30.0,
        premise_hi: float = 30.0,
    ) -> None:
        super().__init__(Ts)
        rule = "2 x 2: [i_L, v_C] gains for each of the two rules"
        arg.require(isinstance(K1, Sequence) and not isinstance(K1, str), "K1", rule, K1, TypeError)
        arg.require(len(K1) == 2, "K1", rule, K1)
        self.K1 = tuple(arg.pair(row, f"K1[{i}]", "two gains [i_L, v_C]") for i, row in enumerate(K1))
        self.K2 = arg.pair(K2, "K2", "two numbers: one integral gain per rule")
        self.premise = arg.choice(premise, "premise", PREMISES)
        self.lo = arg.number(premise_lo, "premise_lo")
        self.hi = arg.number(premise_hi, "premise_hi")
        arg.require(self.lo < self.hi, "premise_lo", f"< premise_hi = {self.hi:g}", premise_lo)
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self.h1 = 1.0

    def memberships(self, p: float) -> tuple[float, float]:
        """Firing strengths `(h_1, h_2)`, which sum to one."""
        h1 = min(1.0, max(0.0, (self.hi - p) / (self.hi - self.lo)))
        return h1, 1.0 - h1

    def step(self, obs: Observation) -> float:
        i_l, v_c = obs.x
        self.integral += (obs.r_prev - obs.y_prev) * self.Ts
        p = {"i_L": i_l, "v_C": v_c, "y": obs.y_prev}[self.premise]
        h = self.memberships(p)
        self.h1 = h[0]
        u = 0.0
        for hl, k1, k2 in zip(h, self.K1, self.K2, strict=True):
            u -= hl * (k1[0] * i_l + k1[1] * v_c + k2 * self.integral)
        return u

    def signals(self) -> tuple[float, ...]:
        return (self.integral, self.h1)
