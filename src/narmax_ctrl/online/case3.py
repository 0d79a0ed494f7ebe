"""Case 3 online: the adaptive predictive NARMAX fuzzy controller (Section 3.2 Steps 4-5, Theorems 2-4).

`AdaptivePredictive.step` runs one period `k` (DESIGN section 4) as one method per numbered step of the exported C
step (`csrc/narmax_ctrl.c`), in its order: `_observe` (what the controller knows at the start, `Period`; histories
and sensitivities start at 0), 1. `_model_update` (Theorem 2, the model switch), 2. `_controller_update` (Theorem 3),
3. `_feedforward` (`u_F` (31), `u_{k-1}` recomputed), 4. `_predictive` (`u_X`, Theorem 3's a-posteriori check, the
switch `s`), 5. `_saturate`, 6. `_theorem4`, 7. `_predict` (`yhat_k` (30), the sensitivities); `_record`.

Float64 throughout; the closed-form Jacobians run in compiled kernels (`jacobians.py`, `kernels.py`). The choices are
in docs/interpretation.md.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import arguments as arg
from ..controllers.base import Controller, Observation
from ..echo import Echo
from ..models import FuzzyController, PlantModel
from ..models.kinds import KINDS, is_model, model_kind
from .echo import EchoFilter
from .jacobians import FuzzyJacobian
from .period import Feedforward, Period, Predictive
from .settings import Case3Settings

SIGNALS = (
    "u_F", "u_X", "s", "yhat", "e_mod", "eta_P", "bound_P", "eta_C", "bound_C", "b0", "switched",
    "W_P_sum", "W_C_sum", "post_fail_P", "post_fail_C", "b0_rejected", "dist_C", "noise", "learning",
)  # fmt: skip
# the slots of `signals()` by name (the exported C step calls them NC_SIG_<NAME>)
(SIG_U_F, SIG_U_X, SIG_S, SIG_YHAT, SIG_E_MOD, SIG_ETA_P, SIG_BOUND_P, SIG_ETA_C, SIG_BOUND_C, SIG_B0, SIG_SWITCHED,
 SIG_W_P_SUM, SIG_W_C_SUM, SIG_POST_FAIL_P, SIG_POST_FAIL_C, SIG_B0_REJECTED, SIG_DIST_C, SIG_NOISE,
 SIG_LEARNING) = range(len(SIGNALS))  # fmt: skip
#: the event counters of a run (`summary`; the exported C step keeps the same, `export_c.COUNTS`)
COUNTS = ("steps", "model_updates", "post_fail_P", "controller_updates", "post_fail_C", "b0_rejected", "switches",
          "s_on", "s_toggles", "saturated", "theorem4_updates", "paused", "trust_projections",
          "reference_jumps")  # fmt: skip


def summarize(counts: dict[str, int]) -> dict[str, float | int]:
    """The run statistics of `metrics.json` from the event counters: the counts and their fractions."""
    c: dict[str, float | int] = {k: int(counts[k]) for k in COUNTS}
    n = max(c["steps"], 1)
    c["s_on_fraction"] = c["s_on"] / n
    c["s_toggle_fraction"] = c["s_toggles"] / n
    c["post_fail_P_fraction"] = c["post_fail_P"] / max(c["model_updates"], 1)
    c["post_fail_C_fraction"] = c["post_fail_C"] / max(c["controller_updates"], 1)
    return c


def dead_zone(e: float, band2: float) -> float:
    """The dead zone's factor on Theorem 4's rate for the error `e` and the band `nf = sqrt(band2)`: `e` times
    it is `e - nf sat(e / nf)`, nothing within the band and the part beyond it outside (1 without a band)."""
    if band2 <= 0:
        return 1.0
    e2 = e * e
    return 1.0 - math.sqrt(band2 / e2) if e2 > band2 else 0.0


class AdaptivePredictive(Controller):
    """The paper's Case 3 controller around a trained plant model (a kind of `models.kinds`) and `FuzzyController`."""

    signal_names = SIGNALS

    def __init__(
        self,
        Ts: float,
        model: PlantModel,
        controller: FuzzyController,
        settings: Case3Settings,
        u_bounds: tuple[float, float],
        rmse_one_step: float,
        b0_offline: float,
        echo: Echo | None = None,
    ) -> None:
        super().__init__(Ts)
        if not is_model(model):
            raise TypeError(f"model must be a plant model of a registered kind ({', '.join(KINDS)}); got "
                            f"{type(model).__name__}")  # fmt: skip
        arg.instance(controller, "controller", FuzzyController, "a FuzzyController")
        arg.instance(settings, "settings", Case3Settings, "a Case3Settings")
        arg.instance(echo, "echo", Echo | None, "an Echo or None")
        settings.check()
        settings = settings.with_echo_delay(echo.schedule.max if echo is not None else 0.0)
        u_bounds = arg.bounds(u_bounds, "u_bounds")
        rmse_one_step, b0_offline = arg.positive(rmse_one_step, "rmse_one_step"), arg.positive(b0_offline, "b0_offline")
        if 0 not in model.u_lags:
            raise ValueError("the plant model must use u_k (u lag 0): the controller acts through it")
        self.s = settings
        self.model0, self.ctrl0 = model, controller
        self.u_lo, self.u_hi = u_bounds
        self.rmse, self.b0_offline = float(rmse_one_step), float(b0_offline)
        #: the plant's echo the model carries (`model.echo`): the loop then runs on the undelayed output
        self.echo = echo
        #: the offline controller's structure check (`offline.inverse_structure`), when built from an offline stage
        self.structure_check: dict[str, Any] = {}
        self.reset()

    @classmethod
    def from_offline(
        cls,
        offline: Any,
        settings: Case3Settings | None = None,
        u_bounds: tuple[float, float] = (-1.0, 1.0),
        Ts: float | None = None,
    ) -> AdaptivePredictive:
        """Case 3 around a trained offline stage (an `offline.OfflineResult`), at the period it was identified at
        unless `Ts` is given."""
        arg.require(all(hasattr(offline, a) for a in ("model", "controller", "metrics", "Ts")), "offline",
                    "an OfflineResult (what train_offline returns)", offline, TypeError)  # fmt: skip
        if offline.controller is None:
            raise ValueError("offline: a model identified from measured records has no controller; Case 3 needs "
                             "an offline stage trained on a plant (train_offline)")  # fmt: skip
        m = offline.metrics
        period = Ts if Ts is not None else offline.Ts
        ctrl = cls(period, offline.model, offline.controller, settings or Case3Settings(), u_bounds,
                   m["model"]["one_step_rmse"], m["controller_structure"]["b0"], offline.echo)  # fmt: skip
        ctrl.structure_check = dict(m["controller_structure"])
        return ctrl

    # -- state ---------------------------------------------------------------------------------------
    def reset(self) -> None:
        self.P = model_kind(self.model0).jacobian(self.model0)
        self.echo_filter = EchoFilter(self.echo) if self.echo is not None else None
        self.C = FuzzyJacobian(self.ctrl0)
        P, C = self.P, self.C
        self.Lu = max(C.q, max(P.u_lags))  # applied-input history u_{k-1..k-Lu}
        self.Ly = max(P.y_lags)
        self.Lr = C.p  # reference history r_{k-1..k-p}
        nP, nC = P.theta.size, C.theta.size
        L = max(self.Lu, self.Ly, self.Lr)
        # row i holds lag i (row 0: this step); one shift per step moves every history at once
        self.hist = np.zeros((L + 1, 5))
        self.u_hist, self.uF_hist = self.hist[:, 0], self.hist[:, 1]  # applied u, u_F
        self.y_hist, self.yh_hist = self.hist[:, 2], self.hist[:, 3]  # measured y (row 1: y_{k-1}), yhat
        self.r_hist = self.hist[: self.Lr + 1, 4]  # r_k, r_{k-1}, ..., r_{k-p}
        self.sens = np.zeros((L + 1, nP + 3 * nC))
        self.GP = self.sens[:, :nP]  # d yhat_{k-j} / d W_P
        self.HU = self.sens[:, nP : nP + nC]  # d u_{k-i} / d W_C (applied u: 0 where saturated)
        self.HF = self.sens[:, nP + nC : nP + 2 * nC]  # d u_F(k-i) / d W_C (for ctrl_hist: u_F)
        self.HY = self.sens[:, nP + 2 * nC :]  # d yhat_{k-j} / d W_C
        self.iu_rows = np.array(P.u_lags)
        self.iy_rows = np.array(P.y_lags)
        self.i_u0 = P.u_lags.index(0)
        self._x = np.zeros(len(P.u_lags) + len(P.y_lags))
        self.x_prev = None  # regressor that produced yhat_{k-1}
        self.d_prev = None  # controller input of step k-1
        self.secant = None  # (yhat_1 - yhat_2) / du of step k-1 (plant_jacobian: difference)
        self.integral_X = 0.0
        self.backlog, self.resuming = 0.0, True  # what Theorem 4 leaves to the integral (`keep_backlog`)
        self.switched = False
        self.good_steps = 0
        self.counts = dict.fromkeys(COUNTS, 0)
        self._s_prev = 0
        self._sX_prev = 0.0  # s u_X of step k-1
        self._sig = np.zeros(len(SIGNALS))
        # robust learning: the offline weights (leakage and trust region) and the noise estimate
        self.thC0 = C.theta.copy()
        self.radius = self.s.trust_radius * float(np.linalg.norm(self.thC0))
        self.noise_ms, self.e_last, self.e_f = 0.0, 0.0, 0.0
        self.in_band_prev = False
        self.gathered = 0  # the periods the noise estimate has gathered
        self.e_ms = 0.0  # the error's mean square over the same periods
        self.dz_scale = 1.0 / math.sqrt(2.0 * self.s.noise_tau)
        self.hold_steps, self.hold = int(self.s.jump_hold / self.Ts + 0.5), 0  # as the C step rounds
        # the last reference given, its last one-period change, what the soft start still holds back
        self.r_raw, self.dr_raw, self.shift = 0.0, 0.0, 0.0
        self.soft_decay = math.exp(-self.Ts / self.s.soft_start) if self.s.soft_start > 0 else 0.0

    # -- one period ------------------------------------------------------------------------------------
    def step(self, obs: Observation) -> float:
        period = self._observe(obs)
        yh1_post = self._model_update(period)  # 1.
        adapted = self._controller_update(period)  # 2.
        ff = self._feedforward(adapted)  # 3.
        pred = self._predictive(period, ff, yh1_post)  # 4.
        u_raw = ff.u_F + pred.s * pred.u_X
        u = self._saturate(u_raw)  # 5.
        saturated = u != u_raw
        du_dW = self._theorem4(period, ff, pred)  # 6.
        yh = self._predict(u, saturated, ff, pred, du_dW)  # 7.
        self._record(obs, period, ff, pred, saturated, yh)
        return u

    def _observe(self, obs: Observation) -> Period:
        """The period's target and measured output, the histories shifted (row 1 becomes "k-1"), the noise
        estimate and the learning gates."""
        s = self.s
        y1, r_k = obs.y_prev, self._shape(obs.r)
        if self.echo_filter is not None:  # the undelayed output and the target of it
            y1, r_k = self.echo_filter.observe(obs.t, y1), self.echo_filter.target(obs.t + self.Ts, r_k)
        self.hist[1:] = self.hist[:-1]
        self.sens[1:] = self.sens[:-1]
        self.y_hist[1], self.r_hist[0] = y1, r_k
        self._sig[:] = 0.0
        started = self.x_prev is not None
        r1 = float(self.r_hist[1])
        e1 = r1 - y1
        # learning pauses while the error is beyond what the offline model's accuracy can explain; the noise
        # estimate gathers the periods whose error, and the one before, lie within that band (a transient's
        # increments, the start-up or a load step, are not noise)
        in_band = not (s.learn_band > 0 and abs(e1) > s.learn_band * self.rmse)
        if started and in_band and self.in_band_prev:
            de = e1 - self.e_last
            self.noise_ms += (0.5 * de * de - self.noise_ms) / s.noise_tau
            self.e_ms += (e1**2 - self.e_ms) / s.noise_tau
            self.gathered += 1
        self.in_band_prev = in_band
        self.e_last = e1
        self.e_f += (self.e_last - self.e_f) / s.noise_tau
        noise = math.sqrt(self.noise_ms)
        # dead zone: Theorem 4 stops while the low-passed error is within what the noise alone would give it
        # (std sigma / sqrt(2 tau)), that band in proportion to how white the error is (sigma^2 over its mean
        # square: about 1 for measurement noise, a few hundredths for a smooth tracking error)
        white = min(self.noise_ms / self.e_ms, 1.0) if self.e_ms > 0 else 0.0
        zone = dead_zone(self.e_f, (s.dead_zone * noise * self.dz_scale) ** 2 * white**s.dead_zone_whiteness)
        # after a reference jump learning pauses while the plant answers it, its delayed echo included; with the
        # dead zone it waits for the noise estimate's first noise_tau periods (before them the band is unknown)
        quiet = not in_band or self.hold > 0 or (s.dead_zone > 0 and self.gathered < s.noise_tau)
        self.hold = max(self.hold - 1, 0)
        return Period(y1, r_k, r1, float(self.yh_hist[1]), started, noise, zone, quiet)

    def _model_update(self, period: Period) -> float:
        """Step 1, Theorem 2 (14): `W_P -= eta_P e_P g_P` with `e_P = yhat_{k-1} - y_{k-1}`, `g_P = d yhat_{k-1} /
        d W_P` (eq. (34), carried by real-time recurrent learning, `du/dW_P = 0`) and `eta_P = min(eta_bar, alpha_P
        2 / (|g_P|^2 + eps))`; rejected if it moves the input gain `b0` out of its band; the a-posteriori check
        (21)-(22) counted. Before it the model switch (Step 4) feeds measured outputs (28) instead of the model's
        own (30) while `|e_P|` is large. Returns `yhat_{k-1}` under the model as updated."""
        s, P, sig = self.s, self.P, self._sig
        e_P = period.yh1 - period.y1
        if period.started and s.model_switch:
            self._update_switch(abs(e_P))
        if not (period.started and s.adapt and s.adapt_model):
            return period.yh1
        g = self.GP[1]
        bound = 2.0 / (g @ g + s.eps)
        eta = min(s.eta_bar_P, s.alpha_P * bound)
        old = P.theta.copy()
        P.theta -= eta * e_P * g
        y_post, b0 = P.value_and_gain(self.x_prev, self.i_u0)
        sig[SIG_ETA_P], sig[SIG_BOUND_P] = eta, bound
        lo, hi = s.b0_band
        if s.b0_guard and not lo * self.b0_offline <= b0 * P.S_u <= hi * self.b0_offline:
            P.theta[:] = old  # the update would move the control direction out of its band
            self.counts["b0_rejected"] += 1
            sig[SIG_B0_REJECTED] = 1.0
            return period.yh1
        self.counts["model_updates"] += 1
        if abs(y_post - period.y1) >= abs(e_P):
            self.counts["post_fail_P"] += 1
            sig[SIG_POST_FAIL_P] = 1.0
        return y_post

    def _controller_update(self, period: Period) -> bool:
        """Step 2, Theorem 3 (23): `W_C -= eta_C e_C g_C` with `e_C = y_{k-1} - r_{k-1}` (`controller_error:
        model`: `yhat_{k-1} - r_{k-1}`) and `g_C = d yhat_{k-1} / d W_C` (eqs. (35)-(36)); whether it ran (not
        before the first period, nor while learning pauses)."""
        s, C = self.s, self.C
        if not (period.started and s.adapt and s.adapt_controller and not period.quiet):
            return False
        e_C = (period.y1 if s.controller_error == "plant" else period.yh1) - period.r1
        g = self.HY[1]
        bound = 2.0 / (g @ g + s.eps)
        eta = min(s.eta_bar_C, s.alpha_C * bound)
        C.theta -= eta * e_C * g
        C.project()
        self.counts["controller_updates"] += 1
        self._sig[SIG_ETA_C], self._sig[SIG_BOUND_C] = eta, bound
        return True

    def _feedforward(self, adapted: bool) -> Feedforward:
        """Step 3: `u_F = C_F(r_k, ..., r_{k-p}, u_{k-1}, ..., u_{k-q})` (31) and its gradients; after a Theorem 3
        update (`adapted`), `u_{k-1}` recomputed with the new `W_C` on its old inputs (its a-posteriori check)."""
        C = self.C
        hist = self.u_hist if self.s.ctrl_hist == "applied" else self.uF_hist
        d = np.concatenate((self.r_hist * C.S_y, hist[1 : C.q + 1] * C.S_u))
        u_F, gd, gth = C.grads(d)
        return Feedforward(u_F, gd, gth, d, C(self.d_prev) if adapted else None)

    def _predictive(self, period: Period, ff: Feedforward, yh1_post: float) -> Predictive:
        """Step 4, (3)-(4), (25): `u_X = C_X(e_{k-1})` and the switch `s`, on where the model predicts that
        `u_F + u_X` brings `r_k` nearer than `u_F` alone; the PI-type term's integral runs while `u_X` is applied
        and does not wind up. Before the switch, Theorem 3's a-posteriori check (`yhat_{k-1}` on the recomputed
        `u_{k-1}`, against `yh1_post`, the model's after step 1), counted."""
        s, P = self.s, self.P
        e1 = period.r1 - period.y1
        pi = s.predictive == "pi"
        u_X = s.Kp_X * e1 + self.integral_X + s.Ki_X * self.Ts * e1 if pi else s.K1 * e1
        if ff.u_prev is not None:
            x = self.x_prev.copy()
            x[self.i_u0] = self._saturate(ff.u_prev + self._sX_prev) * P.S_u
            before = abs(yh1_post - period.r1)
            if abs(P(x) - period.r1) >= before and before > 0:
                self.counts["post_fail_C"] += 1
                self._sig[SIG_POST_FAIL_C] = 1.0
        sw = 1
        if s.switch_s:
            u_1, u_2 = self._saturate(ff.u_F + u_X), self._saturate(ff.u_F)
            xs = self._regressor(u_1, measured=True)
            yh_1 = P(xs)
            xs[self.i_u0] = u_2 * P.S_u
            yh_2 = P(xs)
            sw = 1 if abs(period.r_k - yh_1) < abs(period.r_k - yh_2) else 0
            self.secant = (yh_1 - yh_2) / (u_1 - u_2) if abs(u_1 - u_2) > 1e-9 else None
        winding_up = (ff.u_F + u_X > self.u_hi and e1 > 0) or (ff.u_F + u_X < self.u_lo and e1 < 0)
        if pi and sw and not winding_up:  # the integral runs while its correction is applied
            self.integral_X += s.Ki_X * self.Ts * e1
        return Predictive(u_X, sw)

    def _saturate(self, u: float) -> float:
        """Step 5, `u_k = sat(u_F + s u_X)`: `u` clipped to the input bounds."""
        return min(max(u, self.u_lo), self.u_hi)

    def _theorem4(self, period: Period, ff: Feedforward, pred: Predictive) -> np.ndarray:
        """Step 6, Theorem 4 (24): the correction teaches `C_F` (feedback-error learning), by default the integral
        part of a PI-type `C_X` at the rate `alpha_X / |g|^2` (its path runs through an integrator), slowed by the
        dead zone; then leakage toward the offline weights and the trust region (`_protect`). No update while
        learning pauses (`learn_band`; `jump_hold` s after a reference jump, `_shape`); with `keep_backlog` what the
        integral holds as teaching resumes stays with it (`I - I_resume` is taught). `d u_F / d W_C` (36)."""
        s, C = self.s, self.C
        rec = self.HU if s.ctrl_hist == "applied" else self.HF
        du_dW = ff.gth + (ff.gd[C.p + 1 :] * C.S_u) @ rec[1 : C.q + 1]
        if s.theorem4 and pred.s and period.started and s.adapt:
            if period.quiet:
                self.counts["paused"] += 1
                self.resuming = True
            else:
                if self.resuming and s.keep_backlog:  # the integral keeps what it holds at this period
                    self.backlog = self.integral_X
                self.resuming = False
                # through the integral the teaching signal is itself integrated: the quasi-static loop of
                # feed-forward and integral is stable for eta |g|^2 < 1 (Jury), not the static map's 2
                teach, path = (pred.u_X, 2.0) if s.teach == "u_X" else (self.integral_X - self.backlog, 1.0)
                bound = path / (du_dW @ du_dW + s.eps)
                C.theta += min(s.eta_bar_X, s.alpha_X * period.zone * bound) * teach * du_dW
                self.counts["theorem4_updates"] += 1
        if period.started and s.adapt and (s.theorem4 or s.leak > 0 or self.radius > 0):
            self._protect()  # every period, also while learning pauses (Theorem 3 projects its own step)
        return du_dW

    def _predict(self, u: float, saturated: bool, ff: Feedforward, pred: Predictive, du_dW: np.ndarray) -> float:
        """Step 7: `yhat_k` (30) and the sensitivities advanced (real-time recurrent learning); the input gain `b0`
        at the new regressor among the signals."""
        P = self.P
        self.u_hist[0], self.uF_hist[0] = u, ff.u_F
        self.HU[0] = 0.0 if saturated else du_dW
        self.HF[0] = du_dW
        x = self._regressor(u, measured=self.switched)
        yh, gx, gthP = P.grads(x)
        nu = len(P.u_lags)
        gu = gx[:nu] * P.S_u
        if self.s.plant_jacobian == "difference" and self.secant is not None:
            gu[self.i_u0] = self.secant
        self.GP[0] = gthP
        self.HY[0] = gu @ self.HU[self.iu_rows]
        if not self.switched:  # recurrent: the model's own past outputs carry sensitivities too
            gy = gx[nu:] * P.S_y
            self.GP[0] += gy @ self.GP[self.iy_rows]
            self.HY[0] += gy @ self.HY[self.iy_rows]
        self.yh_hist[0] = yh
        self.x_prev, self.d_prev = x, ff.d
        self._sX_prev = pred.s * pred.u_X
        self._sig[SIG_B0] = gx[self.i_u0] * P.S_u
        return yh

    def _record(self, obs: Observation, period: Period, ff: Feedforward, pred: Predictive, saturated: bool,
                yh: float) -> None:  # fmt: skip
        """The period's counters (`summary()`) and signals (`signals()`), beside those the steps set."""
        c, sw = self.counts, pred.s
        c["steps"] += 1
        c["s_on"] += sw
        c["s_toggles"] += sw != self._s_prev
        c["saturated"] += saturated
        self._s_prev = sw
        if self.echo_filter is not None:
            yh = self.echo_filter.output(obs.t + self.Ts, yh)
        sig, P, C = self._sig, self.P, self.C
        sig[SIG_U_F], sig[SIG_U_X], sig[SIG_S], sig[SIG_YHAT] = ff.u_F, pred.u_X, pred.s, yh
        sig[SIG_E_MOD] = period.yh1 - period.y1 if period.started else 0.0
        sig[SIG_SWITCHED] = float(self.switched)
        sig[SIG_W_P_SUM], sig[SIG_W_C_SUM] = float(P.theta.sum()), float(C.theta.sum())
        dev = C.theta - self.thC0
        sig[SIG_DIST_C] = math.sqrt(dev @ dev)  # np.linalg.norm's sum, without its dispatch
        sig[SIG_NOISE], sig[SIG_LEARNING] = period.noise, float(self.s.adapt and not period.quiet)

    # -- helpers ---------------------------------------------------------------------------------------
    def _regressor(self, u_k: float, measured: bool) -> np.ndarray:
        """Eq. (28) (`measured`: y lags from the plant) or (30) (the model's own outputs); a new array."""
        P, nu = self.P, len(self.P.u_lags)
        x = self._x
        np.multiply(self.u_hist[self.iu_rows], P.S_u, out=x[:nu])
        x[self.i_u0] = u_k * P.S_u
        np.multiply((self.y_hist if measured else self.yh_hist)[self.iy_rows], P.S_y, out=x[nu:])
        return x.copy()

    def _shape(self, r: float) -> float:
        """The target of this period. A reference jump (a one-period change beyond `jump_k` x the offline
        one-step RMSE that also differs from the previous period's change by as much: a fast but smooth
        reference is no jump; the start from the histories at rest onto a raised reference is one) starts the
        learning hold and, with a soft start, is approached exponentially with time constant `soft_start`."""
        jump, self.r_raw = r - self.r_raw, r
        bend, self.dr_raw = jump - self.dr_raw, jump
        level = self.s.jump_k * self.rmse
        if abs(jump) > level and abs(bend) > level:
            self.counts["reference_jumps"] += 1
            self.hold = self.hold_steps
            self.shift += jump
        self.shift *= self.soft_decay
        return r - self.shift

    def _protect(self) -> None:
        """Leakage toward the offline weights, the trust region, the consequents' box (after a C_F step)."""
        s, C = self.s, self.C
        if s.leak > 0:
            C.theta -= s.leak * (C.theta - self.thC0)
        if self.radius > 0:
            dev = C.theta - self.thC0
            n = float(np.sqrt(dev @ dev))
            if n > self.radius:
                C.theta[:] = self.thC0 + dev * (self.radius / n)
                self.counts["trust_projections"] += 1
        C.project()

    def _update_switch(self, err: float) -> None:
        """Step 4: to (28) when the recurrent model is far off, back to (30) after enough good steps."""
        if not self.switched and err > self.s.switch_k * self.rmse:
            self.switched, self.good_steps = True, 0
            self.GP[1:] = 0.0  # the yhat-lag terms of the sensitivities restart from zero
            self.HY[1:] = 0.0
            self.yh_hist[1:] = self.y_hist[1:]
            self.counts["switches"] += 1
        elif self.switched:
            self.good_steps = self.good_steps + 1 if err < self.rmse else 0
            if self.good_steps >= self.s.switch_back_steps:
                self.switched = False

    def signals(self) -> tuple[float, ...]:
        return tuple(self._sig.tolist())

    def summary(self) -> dict[str, float | int]:
        return summarize(self.counts)
