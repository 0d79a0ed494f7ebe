"""Case 3's online settings (a light module: the configuration schema takes its defaults from here)."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

from .. import arguments as arg

#: the paper's online stage as printed (configs/case/case3_paper.yaml): the P-type predictive term under the
#: switch s, Theorems 2 and 3, no Theorem 4, no robust-learning protection
PAPER = {"predictive": "p", "switch_s": True, "adapt_model": True, "adapt_controller": True, "theorem4": False,
         "alpha_X": 0.1, "Ki_X": 50.0, "teach": "u_X", "leak": 0.0, "learn_band": 0.0, "jump_hold": 0.0,
         "soft_start": 0.0}  # fmt: skip


@dataclass(frozen=True)
class Case3Settings:
    adapt_model: bool = False  # Theorem 2 (the paper: on; see case=case3_paper)
    adapt_controller: bool = False  # Theorem 3
    alpha_P: float = 0.1
    alpha_C: float = 0.1
    alpha_X: float = 0.3
    eta_bar_P: float = 10.0
    eta_bar_C: float = 10.0
    eta_bar_X: float = 10.0
    eps: float = 1e-8
    predictive: str = "pi"  # p: u_X = K1 e (the paper) | pi: u_X = Kp_X e + Ki_X sum(e) Ts
    K1: float = 0.1
    Kp_X: float = 0.02
    Ki_X: float = 35.0
    switch_s: bool = False  # the paper's switch s (False: s = 1 every step)
    controller_error: str = "plant"  # plant: y_{k-1} - r_{k-1} | model: yhat_{k-1} - r_{k-1}
    ctrl_hist: str = "applied"  # recursive inputs of C_F: applied u | u_F
    plant_jacobian: str = "backprop"  # backprop | difference (the paper's secant for d yhat / d u_k)
    theorem4: bool = True  # Theorem 4 (24): the correction teaches C_F (feedback-error learning)
    model_switch: bool = True
    switch_k: float = 5.0  # switch to (28) when |e_P| > switch_k * offline one-step RMSE
    switch_back_steps: int = 100  # back to (30) after this many steps with |e_P| below that RMSE
    b0_guard: bool = True
    b0_band: tuple[float, float] = (0.5, 2.0)  # allowed b0 / b0_offline
    # -- robust online learning (docs/interpretation.md, "Robust online learning")
    adapt: bool = True  # False freezes every online update (Theorems 2, 3 and 4) at once
    teach: str = "integral"  # Theorem 4's teaching signal: integral (the correction's integral part) | u_X (all of it)
    #: with teach=integral: what the integral holds when teaching starts or resumes (what it built up while
    #: learning paused: a start-up, a jump) stays with it, and Theorem 4 teaches what it gathers from then on
    keep_backlog: bool = True
    leak: float = 1e-3  # sigma-modification: W_C -= leak (W_C - W_C,offline) every period (0: off)
    trust_radius: float = 0.0  # projection: |W_C - W_C,offline| <= trust_radius |W_C,offline| (0: off)
    learn_band: float = 1.0  # learning pauses while |e_{k-1}| > learn_band * the offline one-step RMSE (0: off)
    dead_zone: float = 3.0  # dead zone: Theorem 4 stops while the low-passed error is within the noise (0: off)
    #: the dead zone's threshold is scaled by the error's whiteness (the noise estimate's square over the error's
    #: mean square, at most 1) to this power: measurement noise keeps it whole, a smooth error all but removes it
    #: (0: the plain dead zone)
    dead_zone_whiteness: float = 4.0
    noise_tau: int = 500  # periods of the noise estimate and of the low-passed error (the dead zone waits for as many)
    #: a reference jump: a one-period change beyond jump_k x the offline one-step RMSE that also differs by as
    #: much from the previous period's change (a fast smooth reference is none; the start from rest onto a
    #: raised reference is one)
    jump_k: float = 5.0
    #: no controller learning for this long after a reference jump [s] (0: off); null: the longest delay of the
    #: echo the offline model found (`tau0 + |tau1|`, so the echo of the jump has arrived; 0 without an echo:
    #: the plant's own answer is held off by `learn_band`)
    jump_hold: float | None = None
    #: the target approaches a jump with this time constant [s] (0: off); errors are still scored against the
    #: raw reference
    soft_start: float = 1e-4

    @classmethod
    def paper(cls, **changes: Any) -> Case3Settings:
        """The paper's online stage as printed (`case=case3_paper`), with `changes`."""
        return replace(cls(), **{**PAPER, **changes})

    def with_echo_delay(self, delay: float) -> Case3Settings:
        """`jump_hold: null` resolved: the echo of a jump arrives within the echo's longest `delay` [s]."""
        return self if self.jump_hold is not None else replace(self, jump_hold=delay)

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        for f in fields(self):  # the kind of each value first: a string or a bool is no rate
            v = getattr(self, f.name)
            if f.type == "bool":
                arg.flag(v, f.name)
            elif f.type == "int":
                arg.integer(v, f.name)
            elif f.type == "float" or (f.type == "float | None" and v is not None):
                arg.number(v, f.name)
            elif f.name == "b0_band":
                arg.pair(v, f.name, "two numbers [lo, hi]")
        for name in ("alpha_P", "alpha_C", "alpha_X"):
            v = getattr(self, name)
            if not 0.0 < v < 1.0:
                raise ValueError(f"{name} must lie in (0, 1) (got {v})")
        for name in ("eta_bar_P", "eta_bar_C", "eta_bar_X", "eps"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0 (got {getattr(self, name)})")
        choices = {"predictive": ("p", "pi"), "controller_error": ("plant", "model"),
                   "ctrl_hist": ("applied", "u_F"), "plant_jacobian": ("backprop", "difference"),
                   "teach": ("integral", "u_X")}  # fmt: skip
        for name, allowed in choices.items():
            arg.choice(getattr(self, name), name, allowed)
        if not (self.switch_k > 0 and self.switch_back_steps >= 1):
            raise ValueError(f"switch_k must be > 0 and switch_back_steps >= 1 (got {self.switch_k}, "
                             f"{self.switch_back_steps})")  # fmt: skip
        if not self.jump_k > 0:
            raise ValueError(f"jump_k must be > 0 (got {self.jump_k})")
        for name in (
            "leak",
            "trust_radius",
            "learn_band",
            "dead_zone",
            "dead_zone_whiteness",
            "jump_hold",
            "soft_start",
        ):
            if getattr(self, name) is not None and not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0 (got {getattr(self, name)})")
        if not self.leak < 1:
            raise ValueError(f"leak must be < 1 (got {self.leak})")
        if not self.noise_tau >= 1:
            raise ValueError(f"noise_tau must be >= 1 (got {self.noise_tau})")
        if self.switch_s and self.theorem4 and self.adapt:
            raise ValueError(
                "switch_s and theorem4 exclude each other: s gates the correction that teaches C_F, "
                "so it learns from a biased few steps (docs/interpretation.md); set case.switch_s=false "
                "or case.theorem4=false"
            )
        if not 0 < self.b0_band[0] < 1 < self.b0_band[1]:
            raise ValueError(f"b0_band must be [lo, hi] with 0 < lo < 1 < hi (got {list(self.b0_band)})")
