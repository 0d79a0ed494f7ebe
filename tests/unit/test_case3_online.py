"""Case 3's online step: reduces to the offline controller, the switch s, the bounds, the counters."""

import numpy as np
import pytest
import torch

from narmax_ctrl.closed_loop import TimeGrid, run
from narmax_ctrl.controllers import Observation
from narmax_ctrl.echo import DelaySchedule, Echo
from narmax_ctrl.models import FuzzyController, NarxPlant
from narmax_ctrl.online import AdaptivePredictive, Case3Settings, NarxJacobian
from narmax_ctrl.online.case3 import dead_zone
from narmax_ctrl.plants import BuckConverter
from narmax_ctrl.signals import Reference, Sine, Step

Ts, N = 1e-4, 300


def models():
    torch.manual_seed(3)
    model = NarxPlant().double()
    with torch.no_grad():
        model.hidden.weight.mul_(0.3)
    return model, FuzzyController(generator=torch.Generator().manual_seed(4)).double()


def closed_loop(settings, n=N):
    model, ctrl = models()
    c3 = AdaptivePredictive(Ts, model, ctrl, settings, (-1.0, 1.0), rmse_one_step=0.05, b0_offline=8.0)
    traj = run(BuckConverter(Ts), c3, Sine(), TimeGrid(Ts, Ts, n * Ts), -1.0, 1.0, 1e3)
    return c3, traj, model, ctrl


def replay_inputs(traj):
    """The data vectors the controller saw: d_k = [S_y r_k, S_y r_{k-1}, S_y r_{k-2}, u_{k-1}, u_{k-2}, u_{k-3}]."""
    r = Sine()(np.arange(len(traj.u) + 1) * Ts)
    u = np.concatenate(([0.0, 0.0, 0.0], traj.u))
    rows = []
    for k in range(len(traj.u)):
        rk = [r[k + 1], r[k] if k >= 1 else 0.0, r[k - 1] if k >= 2 else 0.0]
        rows.append([v / 24 for v in rk] + [u[k + 2], u[k + 1], u[k]])
    return torch.tensor(rows, dtype=torch.float64)


def test_without_adaptation_and_correction_it_is_the_offline_controller():
    s = Case3Settings.paper(adapt_model=False, adapt_controller=False, switch_s=False, K1=0.0, model_switch=False)
    c3, traj, _, ctrl = closed_loop(s)
    with torch.no_grad():
        u_offline = ctrl(replay_inputs(traj)).clamp(-1.0, 1.0).numpy()
    assert np.max(np.abs(traj.u - u_offline)) < 1e-12
    assert c3.counts["model_updates"] == 0 and c3.counts["controller_updates"] == 0


def test_switch_s_keeps_the_correction_when_the_model_predicts_it_helps():
    s = Case3Settings.paper(adapt_model=False, adapt_controller=False, model_switch=False, K1=0.05)
    c3, traj, model, _ = closed_loop(s)
    names = c3.signal_names
    uF, uX, sw = (traj.signals[:, names.index(k)] for k in ("u_F", "u_X", "s"))
    y = np.concatenate(([0.0, 0.0], traj.y))  # y_{k-1} = y[k + 1], y_{k-2} = y[k]
    u = np.concatenate(([0.0, 0.0, 0.0], traj.u))
    r = Sine()(np.arange(1, N + 1) * Ts)
    checked = 0
    for k in range(1, N):
        if abs(uX[k]) < 1e-9:
            continue
        base = [u[k + 2], u[k], y[k + 1] / 24, y[k] / 24]  # u_{k-1}, u_{k-3}, y_{k-1}, y_{k-2}
        with torch.no_grad():
            y1 = float(model(torch.tensor([np.clip(uF[k] + uX[k], -1, 1), *base])))
            y2 = float(model(torch.tensor([np.clip(uF[k], -1, 1), *base])))
        assert sw[k] == float(abs(r[k] - y1) < abs(r[k] - y2)), k
        checked += 1
    assert checked > N // 2 and 0 < sw.mean() < 1


def test_learning_rates_respect_their_bounds_and_counters_add_up():
    s = Case3Settings.paper(alpha_P=0.2, alpha_C=0.05, eta_bar_P=10.0, eta_bar_C=10.0, K1=0.05)
    c3, traj, _, _ = closed_loop(s)
    names = c3.signal_names
    sig = {k: traj.signals[1:, names.index(k)] for k in ("eta_P", "bound_P", "eta_C", "bound_C")}
    updated = sig["bound_P"] > 0
    assert updated.mean() > 0.9
    assert np.all(sig["eta_P"][updated] <= np.minimum(10.0, 0.2 * sig["bound_P"][updated]) * (1 + 1e-12))
    assert np.all(sig["eta_C"] <= np.minimum(10.0, 0.05 * sig["bound_C"]) * (1 + 1e-12) + 1e-300)
    summary = c3.summary()
    assert summary["steps"] == N and summary["model_updates"] + summary["b0_rejected"] == N - 1
    assert 0.0 <= summary["post_fail_P_fraction"] <= 1.0 and summary["s_on"] <= N


def test_settings_are_checked():
    with pytest.raises(ValueError, match="alpha_C"):
        Case3Settings(alpha_C=1.0).check()
    with pytest.raises(ValueError, match="plant_jacobian"):
        Case3Settings(plant_jacobian="secant").check()


# -- robust online learning (the default line: PI-type correction teaching C_F, Theorem 4) -----------------
def test_adapt_false_freezes_every_update():
    """`adapt=False` on top of every update switched on: no weight moves, no update is counted."""
    s = Case3Settings(adapt=False, adapt_model=True, adapt_controller=True, theorem4=True)
    c3, traj, _, _ = closed_loop(s)
    theta_P0 = NarxJacobian(c3.model0).theta  # the offline weights, read afresh from the module
    assert np.array_equal(c3.P.theta, theta_P0) and np.array_equal(c3.C.theta, c3.thC0)
    c = c3.summary()
    assert c["model_updates"] == c["controller_updates"] == c["theorem4_updates"] == 0
    assert np.all(traj.signals[:, c3.signal_names.index("learning")] == 0)


def test_trust_region_holds_every_step():
    s = Case3Settings(leak=0.0, learn_band=0.0, alpha_X=0.9, trust_radius=1e-3, dead_zone=0.0)
    c3, traj, _, _ = closed_loop(s)
    dist = traj.signals[:, c3.signal_names.index("dist_C")]
    radius = 1e-3 * np.linalg.norm(c3.thC0)
    assert dist.max() <= radius * (1 + 1e-9) and c3.summary()["trust_projections"] > 0


def test_leakage_pulls_toward_the_offline_weights():
    """With the teacher silenced (no integral action), the leakage alone decays a displacement geometrically."""
    s = Case3Settings(Ki_X=0.0, Kp_X=0.0, leak=0.01, learn_band=0.0)
    model, ctrl = models()
    c3 = AdaptivePredictive(Ts, model, ctrl, s, (-1.0, 1.0), rmse_one_step=0.05, b0_offline=8.0)
    c3.C.theta[-ctrl.M :] += 0.01  # displace the consequents
    c3.C.refresh()
    start = np.linalg.norm(c3.C.theta - c3.thC0)
    plant, ref = BuckConverter(Ts), Sine()
    y = plant.reset()
    for k in range(101):  # the first step only starts the histories; 100 leaking steps follow
        y = plant.step(c3.step(Observation(k, k * Ts, float(ref(np.array([(k + 1) * Ts]))[0]), 0.0, y, (), 0.0)))
    assert np.linalg.norm(c3.C.theta - c3.thC0) == pytest.approx(start * 0.99**100, rel=1e-9)


def test_learning_pauses_outside_the_band():
    s = Case3Settings(learn_band=1e-6)  # every error is "too large": nothing is learned
    c3, _, _, _ = closed_loop(s)
    c = c3.summary()
    assert c["theorem4_updates"] == 0 and c["paused"] == N - 1


def test_noise_estimate_reads_white_noise():
    """The running estimate sqrt(mean((e_k - e_{k-1})^2) / 2) is that statistic of the run's tracking error,
    and on a noisy measurement it is at least the noise's std: in the loop, the controller's reaction to the
    noise adds to the differences (1.20-1.26 times the std over plant seeds 0-5; 0.0007 V noise-free)."""
    s = Case3Settings(adapt=False, noise_tau=200, learn_band=0.0)  # no band: every period counts
    model, ctrl = models()
    c3 = AdaptivePredictive(Ts, model, ctrl, s, (-1.0, 1.0), rmse_one_step=0.05, b0_offline=8.0)
    plant = BuckConverter(Ts, noise_std=0.05, seed=1)
    traj = run(plant, c3, Sine(), TimeGrid(Ts, Ts, 3000 * Ts), -1.0, 1.0, 1e3)
    noise = np.median(traj.signals[1000:, c3.signal_names.index("noise")])
    e = (traj.r - traj.y)[1000:]
    assert noise == pytest.approx(np.sqrt(np.mean(np.diff(e) ** 2) / 2), rel=0.1)
    assert 0.05 <= noise <= 1.35 * 0.05


def test_the_noise_estimate_leaves_out_the_periods_outside_the_learning_band():
    """A start from rest onto 12 V: the estimate gathers `(e_k - e_{k-1})^2 / 2` only where both errors lie within
    the band, recomputed here from the run's errors; the start's transient then leaves it far below the
    estimate over every period."""
    model, ctrl = models()
    raised = Sine(amplitude=4.0, offset=12.0)
    est = {}
    for band in (0.0, 1.0):
        s = Case3Settings(adapt=False, noise_tau=50, learn_band=band, soft_start=0.0, jump_hold=0.0)
        c3 = AdaptivePredictive(Ts, model, ctrl, s, (-1.0, 1.0), rmse_one_step=0.05, b0_offline=8.0)
        traj = run(BuckConverter(Ts), c3, raised, TimeGrid(Ts, Ts, N * Ts), -1.0, 1.0, 1e3)
        e = np.concatenate(([0.0], traj.r - traj.y))  # the error step k sees: r_{k-1} - y_{k-1} (0 at rest)
        inside = np.abs(e) <= band * 0.05 if band > 0 else np.ones(len(e), bool)
        ms, expected = 0.0, []
        for k in range(N):
            if k >= 1 and inside[k] and inside[k - 1]:
                ms += (0.5 * (e[k] - e[k - 1]) ** 2 - ms) / 50
            expected.append(np.sqrt(ms))
        est[band] = traj.signals[:, c3.signal_names.index("noise")]
        assert np.allclose(est[band], expected, rtol=1e-9, atol=1e-15), band
    assert est[1.0][-1] < 0.1 * est[0.0][-1]


def test_the_dead_zone_reads_the_errors_whiteness():
    """The noise estimate's square over the error's mean square (the dead zone's threshold scales with it): 1
    for a white error (its increments' half mean square is its mean square), near 0 for a smooth one. With
    these untrained models the tracking error is large, so measurement noise of 0.05 V is a quarter of the
    error's mean square (0.23 measured); the noise-free loop's error is smooth (4e-6)."""
    white = {}
    for noise in (0.0, 0.05):
        s = Case3Settings(adapt=False, noise_tau=200, learn_band=0.0)
        model, ctrl = models()
        c3 = AdaptivePredictive(Ts, model, ctrl, s, (-1.0, 1.0), rmse_one_step=0.05, b0_offline=8.0)
        run(BuckConverter(Ts, noise_std=noise, seed=1), c3, Sine(), TimeGrid(Ts, Ts, 3000 * Ts), -1.0, 1.0, 1e3)
        white[noise] = c3.noise_ms / c3.e_ms
    assert 0.1 < white[0.05] <= 1.0 and white[0.0] < 1e-4, white


@pytest.mark.parametrize("nf", [0.0, 1e-6, 0.3])
def test_the_dead_zone_takes_the_band_off_the_error(nf):
    """`e` times the factor is the error with the band taken off, `e - nf sat(e / nf)`: zero within the band,
    continuous at its edge, the factor rising to 1 far outside; 1 everywhere without a band."""
    errors = np.concatenate([np.linspace(-2.0, 2.0, 401), [nf, -nf, 1.0001 * nf, 1e3 * nf]])
    for e in errors:
        expected = e - nf * np.clip(e / nf, -1.0, 1.0) if nf > 0 else e
        assert e * dead_zone(float(e), nf * nf) == pytest.approx(expected, abs=1e-12)
        assert 0.0 <= dead_zone(float(e), nf * nf) <= 1.0


def test_with_the_dead_zone_learning_waits_for_the_noise_estimate():
    """The dead zone's band is unknown until the noise estimate has gathered `noise_tau` periods (every period
    from the second, with no learning band): Theorem 4 waits for them, and without the dead zone it does not."""
    tau = 100
    learning = {}
    for dz in (3.0, 0.0):
        s = Case3Settings(learn_band=0.0, jump_hold=0.0, soft_start=0.0, noise_tau=tau, dead_zone=dz)
        c3, traj, _, _ = closed_loop(s)
        learning[dz] = traj.signals[:, c3.signal_names.index("learning")]
    assert np.all(learning[3.0][:tau] == 0) and np.all(learning[3.0][tau:] == 1)
    assert np.all(learning[0.0][1:] == 1)


def test_keep_backlog_leaves_what_the_integral_holds_when_teaching_starts_to_it():
    """After a 50-period learning hold the integral holds the start's correction: with `keep_backlog` the first
    teaching period teaches nothing of it (without leakage `W_C` is still the offline one), without it the whole
    integral is taught at once; both learn afterwards."""
    model, ctrl = models()
    raised = Sine(amplitude=4.0, offset=12.0)
    dist = {}
    for keep in (True, False):
        s = Case3Settings(jump_hold=50 * Ts, learn_band=0.0, leak=0.0, keep_backlog=keep, dead_zone=0.0)
        c3 = AdaptivePredictive(Ts, model, ctrl, s, (-1.0, 1.0), rmse_one_step=0.05, b0_offline=8.0)
        traj = run(BuckConverter(Ts), c3, raised, TimeGrid(Ts, Ts, N * Ts), -1.0, 1.0, 1e3)
        dist[keep] = traj.signals[:, c3.signal_names.index("dist_C")]
        assert np.all(dist[keep][:50] == 0) and dist[keep][-1] > 0, keep
    assert dist[True][50] == 0 and dist[False][50] > 0


def test_switch_s_and_theorem4_exclude_each_other():
    with pytest.raises(ValueError, match="switch_s and theorem4"):
        Case3Settings(switch_s=True, theorem4=True).check()
    Case3Settings(switch_s=True, theorem4=True, adapt=False).check()  # frozen: nothing is taught
    with pytest.raises(ValueError, match="teach"):
        Case3Settings(teach="all").check()


def test_a_reference_jump_holds_learning_for_jump_hold():
    """The start onto a reference away from rest is a jump: Theorem 4 pauses for exactly `jump_hold`; a sine
    from 0 moves less than the one-step RMSE per period and is never one."""
    hold = 50 * Ts
    model, ctrl = models()
    raised = Sine(amplitude=4.0, offset=12.0)  # r(0) = 12: a 12 V jump from the histories at rest
    c3 = AdaptivePredictive(Ts, model, ctrl, Case3Settings(jump_hold=hold, learn_band=0.0, dead_zone=0.0), (-1.0, 1.0),
                            rmse_one_step=0.05, b0_offline=8.0)  # fmt: skip
    traj = run(BuckConverter(Ts), c3, raised, TimeGrid(Ts, Ts, N * Ts), -1.0, 1.0, 1e3)
    learning = traj.signals[:, c3.signal_names.index("learning")]
    assert np.all(learning[:50] == 0) and np.all(learning[50:] == 1)
    c = c3.summary()
    assert c["reference_jumps"] == 1 and c["theorem4_updates"] == N - 50 and c["paused"] == 49  # step 0 starts
    smooth, _, _, _ = closed_loop(Case3Settings(jump_hold=hold, learn_band=0.0, dead_zone=0.0))  # 12 sin 30t from 0
    assert smooth.summary()["reference_jumps"] == 0 and smooth.summary()["theorem4_updates"] == N - 1
    # 12 sin 300t moves 7x the RMSE per period near its zero crossings, but smoothly: its start is the one jump
    held = Case3Settings(jump_hold=hold, learn_band=0.0, dead_zone=0.0)
    fast = AdaptivePredictive(Ts, model, ctrl, held, (-1.0, 1.0), rmse_one_step=0.05, b0_offline=8.0)
    run(BuckConverter(Ts), fast, Sine(omega=300.0), TimeGrid(Ts, Ts, N * Ts), -1.0, 1.0, 1e3)
    assert fast.summary()["reference_jumps"] == 1 and fast.summary()["theorem4_updates"] == N - 50


class Approach(Reference):
    """12 V approached from rest with time constant `T`: the soft start's target written out."""

    T = 2 * Ts

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return 12.0 - 12.0 * np.exp(-np.asarray(t, float) / self.T)


def test_soft_start_is_the_reference_approached_from_rest():
    """Frozen Case 3 with `soft_start` on a 12 V step at t = 0 applies exactly the inputs of the same controller
    without it fed the exponential approach `12 (1 - exp(-t / T))`; the plant still faces the raw step."""
    model, ctrl = models()
    grid = TimeGrid(Ts, Ts, N * Ts)
    soft = AdaptivePredictive(Ts, model, ctrl, Case3Settings(adapt=False, soft_start=Approach.T), (-1.0, 1.0),
                              0.05, 8.0)  # fmt: skip
    a = run(BuckConverter(Ts), soft, Step(0.0, 12.0, 0.0), grid, -1.0, 1.0, 1e3)
    plain = AdaptivePredictive(Ts, model, ctrl, Case3Settings(adapt=False, soft_start=0.0), (-1.0, 1.0), 0.05, 8.0)
    b = run(BuckConverter(Ts), plain, Approach(), grid, -1.0, 1.0, 1e3)
    assert np.allclose(a.u, b.u, rtol=0, atol=1e-9) and np.all(a.r == 12.0)
    assert soft.summary()["reference_jumps"] == 1


def test_the_default_jump_hold_is_the_longest_delay_of_the_models_echo():
    """`jump_hold: null` holds learning for the echo's `tau0 + |tau1|` (in periods, rounded as the C step
    does), and for no time without an echo."""
    model, ctrl = models()
    echo = Echo(0.1, DelaySchedule(3e-3, 2e-3, 10.0), Ts)
    with_echo = AdaptivePredictive(Ts, model, ctrl, Case3Settings(), (-1.0, 1.0), 0.05, 8.0, echo)
    assert with_echo.s.jump_hold == pytest.approx(5e-3) and with_echo.hold_steps == round(5e-3 / Ts)
    without = AdaptivePredictive(Ts, model, ctrl, Case3Settings(), (-1.0, 1.0), 0.05, 8.0)
    assert without.s.jump_hold == 0.0 and without.hold_steps == 0
    given = AdaptivePredictive(Ts, model, ctrl, Case3Settings(jump_hold=1e-3), (-1.0, 1.0), 0.05, 8.0, echo)
    assert given.hold_steps == 10


def test_jump_options_are_checked():
    for name in ("jump_hold", "soft_start"):
        with pytest.raises(ValueError, match=name):
            Case3Settings(**{name: -1.0}).check()
