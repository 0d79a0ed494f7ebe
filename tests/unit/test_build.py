"""The build layer (configuration -> objects) and the plant scales the offline stage derives."""

import math

import numpy as np
import pytest

from narmax_ctrl import build
from narmax_ctrl.config import (
    BuckCfg,
    ConfigError,
    ExcitationCfg,
    PICfg,
    PluginCaseCfg,
    PluginPlantCfg,
    ScenarioCfg,
    TankCfg,
    TrainOfflineConfig,
    normalize,
)
from narmax_ctrl.controllers import DiscretePI
from narmax_ctrl.offline import scales
from narmax_ctrl.plants import BuckConverter, HeatedTank, Plant


class FirstOrder(Plant):
    """`y' = (K u - y) / tau`, stepped exactly; it records the runtime values it was given."""

    def __init__(self, Ts: float, *, K: float = 3.0, tau: float = 0.1, seed: int | None = None) -> None:
        super().__init__(Ts)
        self.K, self.a, self.seed = K, math.exp(-Ts / tau), seed
        self.reset()

    def reset(self) -> float:
        self.y, self._t = 0.0, 0.0
        return 0.0

    def step(self, u: float) -> float:
        self.y = self.a * self.y + (1 - self.a) * self.K * u
        self._t += self.Ts
        return self.y

    @property
    def t(self) -> float:
        return self._t

    @property
    def state(self) -> tuple[float, ...]:
        return (self.y,)


class NoSeed(FirstOrder):
    def __init__(self, Ts: float, *, K: float = 3.0) -> None:
        super().__init__(Ts, K=K)


HERE = f"{__name__}"


def test_shipped_plants_build_through_their_target():
    p = build.plant(BuckCfg(delay=False), 1e-4, seed=3)
    assert isinstance(p, BuckConverter) and p.zeta == 0.0 and p.seed == 3 and p.Ts == 1e-4
    t = build.plant(TankCfg(tau=30.0), 2.0, seed=0)
    assert isinstance(t, HeatedTank) and t.Ts == 2.0


def test_runtime_values_reach_only_constructors_that_ask():
    p = build.plant(PluginPlantCfg(name="fo", Ts=0.01, _target_=f"{HERE}.FirstOrder", kwargs={"K": 2.0}), 0.01, 7)
    assert (p.K, p.seed, p.Ts) == (2.0, 7, 0.01)
    q = build.plant(PluginPlantCfg(name="ns", Ts=0.01, _target_=f"{HERE}.NoSeed", kwargs={}), 0.01, 7)
    assert q.seed is None  # it did not ask for the seed
    with pytest.raises(ConfigError, match="scenario.load_step change the buck converter's load"):
        build.plant(PluginPlantCfg(name="ns", Ts=0.01, _target_=f"{HERE}.NoSeed"), 0.01, 0,
                    ScenarioCfg(load_step=[1.0, 4.0]))  # fmt: skip


def test_constructor_errors_become_config_errors_naming_the_group():
    with pytest.raises(ConfigError, match=r"^plant\.integrator must be one of"):
        build.plant(BuckCfg(integrator="euler"), 1e-4, 0)
    with pytest.raises(ConfigError, match=r"^case\.Kp must be >= 0 \(got -1\.0\)"):
        build.controller(PICfg(Kp=-1.0), 1e-4, (-1.0, 1.0))
    with pytest.raises(ConfigError, match="case.gain: DiscretePI takes no such argument"):
        build.controller(PluginCaseCfg(name="x", _target_="narmax_ctrl.controllers.DiscretePI", kwargs={"gain": 1}),
                         1e-4, (-1.0, 1.0))  # fmt: skip


def test_schema_defaults_are_the_constructors():
    pi = build.controller(PICfg(), 1e-4, (0.0, 1.0))
    assert isinstance(pi, DiscretePI) and (pi.Kp, pi.Ki) == (DiscretePI(1e-4).Kp, DiscretePI(1e-4).Ki)
    assert (pi.lo, pi.hi) == (0.0, 1.0)  # the run's input bounds, handed over because it asks for u_bounds


def test_plugin_nodes_are_typed_and_checked():
    cfg = TrainOfflineConfig(plant={"_target_": f"{HERE}.FirstOrder", "Ts": 0.01, "K": 2.0}, scenario=ScenarioCfg())
    c = normalize(cfg)
    assert isinstance(c.plant, PluginPlantCfg) and c.plant.kwargs == {"K": 2.0} and c.plant.name == "FirstOrder"
    with pytest.raises(ConfigError, match="plant.Ts must be given"):
        normalize(TrainOfflineConfig(plant={"_target_": f"{HERE}.FirstOrder"}, scenario=ScenarioCfg()))
    with pytest.raises(ConfigError, match="a plug-in names its class with _target_"):
        normalize(TrainOfflineConfig(plant={"Ts": 1.0}, scenario=ScenarioCfg()))


def test_settling_time_of_a_first_order_lag_is_tau_ln_50():
    """The probe's 2 % settling time against the analytic one (tau ln 50), to within one period."""
    for tau in (0.05, 0.3):
        p = FirstOrder(1e-3, tau=tau)
        assert scales.settling_time(p, 0.2, 0.8) == pytest.approx(tau * math.log(50), abs=1.5e-3)


def test_the_buck_converters_stated_time_scale_is_what_a_probe_measures():
    """The buck states 12.5 ms: a step from rest (where the delay is 10 ms) settles in about that (DESIGN: 12 ms);
    later, where the delay is shorter, faster (the stated value is the slow case)."""
    from_rest = scales.settling_time(BuckConverter(1e-4), 0.0, 0.5, steps=2000, hold=0)
    assert from_rest == pytest.approx(BuckConverter.time_scale, rel=0.25)
    assert scales.settling_time(BuckConverter(1e-4), 0.0, 0.3) < from_rest


def test_derived_excitation_equals_the_buck_defaults_in_seconds():
    """The multiples reproduce the seconds the buck converter was tuned with, exactly (same data, same numbers)."""
    ex = scales.excitation_seconds(ExcitationCfg(), BuckConverter.time_scale, scales.Scales(1.0, 24.0))
    assert (ex.block_s, ex.slow_hold_min_s, ex.slow_hold_max_s, ex.lp_tau_s) == (0.1, 0.01, 0.04, 0.002)
    assert (ex.fast_amp, ex.margin) == (0.1, 0.12)
    given = scales.excitation_seconds(ExcitationCfg(block_s=0.5), 1.0, scales.Scales(2.0, 1.0))
    assert given.block_s == 0.5 and given.slow_hold_min_s == 0.8 and given.fast_amp == 0.2


def test_scales_from_the_plant_else_from_the_reference_and_bounds():
    r = 1.0 + 0.5 * np.sin(np.linspace(0, 6.3, 100))
    assert scales.scales(BuckConverter(1e-4), r, (-1.0, 1.0)) == scales.Scales(1.0, 24.0)
    s = scales.scales(FirstOrder(1e-3), r, (0.0, 4.0))
    assert s.input == 4.0 and s.output == pytest.approx(2 * r.max())
