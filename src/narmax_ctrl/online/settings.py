"""Case 3's online settings (a light module: the configuration schema takes its defaults from here)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Case3Settings:
    adapt_model: bool = True
    adapt_controller: bool = True
    alpha_P: float = 0.1
    alpha_C: float = 0.1
    alpha_X: float = 0.1
    eta_bar_P: float = 10.0
    eta_bar_C: float = 10.0
    eta_bar_X: float = 10.0
    eps: float = 1e-8
    predictive: str = "p"  # p: u_X = K1 e (the paper) | pi: u_X = Kp_X e + Ki_X sum(e) Ts
    K1: float = 0.1
    Kp_X: float = 0.02
    Ki_X: float = 50.0
    switch_s: bool = True  # the paper's switch s (False: s = 1 every step)
    controller_error: str = "plant"  # plant: y_{k-1} - r_{k-1} | model: yhat_{k-1} - r_{k-1}
    ctrl_hist: str = "applied"  # recursive inputs of C_F: applied u | u_F
    plant_jacobian: str = "backprop"  # backprop | difference (the paper's secant for d yhat / d u_k)
    theorem4: bool = False
    model_switch: bool = True
    switch_k: float = 5.0  # switch to (28) when |e_P| > switch_k * offline one-step RMSE
    switch_back_steps: int = 100  # back to (30) after this many steps with |e_P| below that RMSE
    b0_guard: bool = True
    b0_band: tuple[float, float] = (0.5, 2.0)  # allowed b0 / b0_offline

    def check(self) -> None:
        for name in ("alpha_P", "alpha_C", "alpha_X"):
            v = getattr(self, name)
            if not 0.0 < v < 1.0:
                raise ValueError(f"{name} must lie in (0, 1) (got {v})")
        for name in ("eta_bar_P", "eta_bar_C", "eta_bar_X", "eps"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0 (got {getattr(self, name)})")
        choices = {"predictive": ("p", "pi"), "controller_error": ("plant", "model"),
                   "ctrl_hist": ("applied", "u_F"), "plant_jacobian": ("backprop", "difference")}  # fmt: skip
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed} (got {getattr(self, name)!r})")
        if not (self.switch_k > 0 and self.switch_back_steps >= 1):
            raise ValueError(f"switch_k must be > 0 and switch_back_steps >= 1 (got {self.switch_k}, "
                             f"{self.switch_back_steps})")  # fmt: skip
        if not 0 < self.b0_band[0] < 1 < self.b0_band[1]:
            raise ValueError(f"b0_band must be [lo, hi] with 0 < lo < 1 < hi (got {list(self.b0_band)})")
