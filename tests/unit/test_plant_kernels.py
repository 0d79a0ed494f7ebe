"""The compiled buck converter step against the same code interpreted, and its delayed output against
`DelayedOutput.output`: equal to the last bit."""

import numpy as np
import pytest

from narmax_ctrl.plants import BuckConverter, kernels

CASES = [{}, {"uncertainty": False, "delay": False}, {"load_step": (0.01, 4.0), "vin_step": (0.02, 26.0)},
         {"noise_std": 0.05, "seed": 3}, {"history_dt": 1e-5}, {"zeta": 0.3, "tau0": 2e-3}]  # fmt: skip


def drive(plant: BuckConverter, n: int = 400) -> np.ndarray:
    u = 0.3 + 0.4 * np.sign(np.sin(2 * np.pi * 50 * np.arange(n) * plant.Ts))
    return plant.simulate(u).y


@pytest.mark.parametrize("Ts", [1e-4, 1e-5])
@pytest.mark.parametrize("kw", CASES)
def test_compiled_step_is_the_interpreted_one(Ts, kw):
    compiled, interpreted = BuckConverter(Ts, **kw), BuckConverter(Ts, **kw)
    interpreted._kernel = kernels.buck_step.py_func
    assert np.array_equal(drive(compiled), drive(interpreted))
    assert compiled.state == interpreted.state


def test_compiled_delayed_output_is_delayed_output():
    plant = BuckConverter(1e-4)
    drive(plant)
    hist, t, p = plant._hist, plant.t, plant.p
    for w in (0.0, 1.5, -3.0):
        expected = hist.output(t, w)
        got = kernels.delayed_output(hist.buf, hist.newest, hist.h, t, w, hist.zeta, hist.n_terms, p.tau0, p.tau_omega)
        assert got == expected
