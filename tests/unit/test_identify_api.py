"""`identify(u, y, Ts)`: a plant model from arrays, checked against a known linear ARX system."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import narmax_ctrl as nc
from narmax_ctrl.config import ModelCfg, PolyCfg

TS = 0.01
#: y_k = 1.2 y_{k-1} - 0.5 y_{k-2} + 0.4 u_k + 0.2 u_{k-1}: poles 0.6 +/- 0.37j, stable
A1, A2, B0, B1 = 1.2, -0.5, 0.4, 0.2
TRUE_TERMS = {"y(k-1)": A1, "y(k-2)": A2, "u(k)": B0, "u(k-1)": B1}
#: a small search (linear terms, no noise model, no echo): the same stage in seconds
FAST = nc.OfflineSettings(model=dataclasses.replace(ModelCfg(), echo="off", poly=PolyCfg(degree=1, max_y_lag=3,
                          noise_lags=[], cv_repeats=1)), progress=False)  # fmt: skip


def arx(u: np.ndarray) -> np.ndarray:
    """The true system from rest."""
    y = np.zeros(len(u))
    for k in range(len(u)):
        y[k] = B0 * u[k] + (A1 * y[k - 1] + B1 * u[k - 1] if k >= 1 else 0.0) + (A2 * y[k - 2] if k >= 2 else 0.0)
    return y


class ARXPlant(nc.Plant):
    """The true system behind the `Plant` interface."""

    state_names = ("y",)

    def reset(self) -> float:
        self._k, self._u1, self._y1, self._y2 = 0, 0.0, 0.0, 0.0
        return 0.0

    def step(self, u: float) -> float:
        y = A1 * self._y1 + A2 * self._y2 + B0 * u + B1 * self._u1
        self._k, self._u1, self._y1, self._y2 = self._k + 1, u, y, self._y1
        return y

    @property
    def t(self) -> float:
        return self._k * self.Ts

    @property
    def state(self) -> tuple[float]:
        return (self._y1,)


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    u = np.random.default_rng(0).uniform(-1.0, 1.0, 600)
    return nc.identify(u, arx(u), TS, FAST, tmp_path_factory.mktemp("identify"))


def test_the_coefficients_of_a_linear_arx_system_are_recovered(fitted):
    terms = dict(fitted.terms())
    for name, value in TRUE_TERMS.items():
        assert terms[name] == pytest.approx(value, abs=1e-8)
    for name in set(terms) - set(TRUE_TERMS):  # a term the noise-free record cannot tell from zero
        assert abs(terms[name]) < 1e-8, name
    assert isinstance(fitted.model, nc.PolyNarx)
    assert fitted.describe().startswith("y(k) = ") and "y(k-2)" in fitted.describe()


def test_a_run_folder_loads_the_same_model(fitted):
    loaded = nc.IdentifiedModel.load(fitted.folder)
    assert loaded.Ts == TS and loaded.terms() == fitted.terms()
    u = np.random.default_rng(3).uniform(-1, 1, 100)
    np.testing.assert_array_equal(loaded.simulate(u), fitted.simulate(u))
    assert loaded.validate(u, arx(u))["extrapolation"] == fitted.validate(u, arx(u))["extrapolation"]


def test_one_step_prediction_is_the_model_applied_by_hand(fitted):
    rng = np.random.default_rng(1)
    u, y = rng.uniform(-1, 1, 200), rng.normal(size=200)  # any record: the prediction uses its measured past
    m, by_hand = fitted.max_lag, np.zeros(200)
    for name, c in fitted.terms():  # linear terms: "u(k-i)", "y(k-j)", "1"
        if name == "1":
            by_hand[m:] += c
            continue
        lag = 0 if name == "u(k)" else int(name[4:-1])
        by_hand[m:] += c * (u if name[0] == "u" else y)[m - lag : 200 - lag]
    pred = fitted.predict(u, y)
    assert np.isnan(pred[:m]).all() and m >= 2
    np.testing.assert_allclose(pred[m:], by_hand[m:], rtol=1e-12, atol=1e-12)


def test_the_free_run_tracks_the_true_system(fitted):
    u = np.sin(np.arange(500) * 0.05) + 0.3 * np.sign(np.sin(np.arange(500) * 0.013))  # unlike the record's
    y = arx(u)
    np.testing.assert_allclose(fitted.simulate(u), y, atol=1e-6 * np.abs(y).max())
    rep = fitted.validate(u, y)
    assert rep["free_run_nrmse"] < 1e-6 and rep["one_step_nrmse"] < 1e-6
    assert rep["free_run_diverged_at"] is None and rep["n_samples"] == 500 - fitted.max_lag


def test_validate_reports_a_wrong_model_as_wrong(fitted):
    u = np.random.default_rng(2).uniform(-1, 1, 400)
    rep = fitted.validate(u, arx(u) + 0.5 * np.roll(u, 3))  # an input path the model lacks
    assert rep["free_run_nrmse"] > 0.1
    assert not rep["correlation"]["passed"]


def test_the_identified_model_in_the_closed_loop_matches_the_true_system(fitted):
    ref, bounds = nc.Step(initial=0.0, final=1.0, time=0.05), (-2.0, 2.0)
    runs = [nc.run_closed_loop(p, nc.DiscretePI(TS, Kp=0.2, Ki=20.0, u_bounds=bounds), ref, 2.0, u_bounds=bounds)
            for p in (fitted.as_plant(), ARXPlant(TS))]  # fmt: skip
    model, true = runs
    assert model.stop_reason is None and model.n_valid == true.n_valid == 200
    assert abs(true.y[-1] - 1.0) < 1e-3  # the PI settles the true system on the step
    np.testing.assert_allclose(model.y, true.y, atol=1e-6)
    np.testing.assert_allclose(model.u, true.u, atol=1e-6)


BAD_ARRAYS = [
    ({"u": np.zeros(100), "y": np.zeros(99)}, ValueError, "same length"),
    ({"u": np.r_[np.zeros(99), np.nan], "y": np.zeros(100)}, ValueError, "^u must hold finite numbers only"),
    ({"u": np.zeros(100), "y": np.r_[np.inf, np.zeros(99)]}, ValueError, "^y must hold finite numbers only"),
    ({"u": np.zeros(10), "y": np.zeros(10)}, ValueError, "^u must hold at least 50 samples"),
    ({"u": np.zeros((100, 2)), "y": np.zeros(100)}, ValueError, r"^u must be a 1-D array \(got shape \(100, 2\)\)"),
    ({"u": np.zeros(100), "y": np.zeros((1, 100))}, ValueError, "^y must be a 1-D array"),
    ({"u": ["a"] * 100, "y": np.zeros(100)}, TypeError, "^u must be a 1-D array of numbers"),
    ({"u": None, "y": np.zeros(100)}, TypeError, "^u must be a 1-D array of numbers"),
    ({"u": np.zeros(100), "y": np.zeros(100), "Ts": 0.0}, ValueError, "^Ts must be > 0"),
    ({"u": np.zeros(100), "y": np.zeros(100), "Ts": "0.01"}, TypeError, "^Ts must be a number"),
    ({"u": np.zeros(100), "y": np.zeros(100), "settings": {}}, TypeError, "^settings must be an OfflineSettings"),
]


@pytest.mark.parametrize("kwargs,error,message", BAD_ARRAYS)
def test_bad_arrays_are_refused_naming_the_argument(tmp_path, kwargs, error, message):
    with pytest.raises(error, match=message):
        nc.identify(**{"Ts": TS, **kwargs}, out_dir=tmp_path / "never")
    assert not (tmp_path / "never").exists()  # before any work


@pytest.mark.parametrize("method", ["predict", "validate"])
def test_the_models_methods_refuse_bad_arrays_too(fitted, method):
    with pytest.raises(ValueError, match="^u and y must have the same length"):
        getattr(fitted, method)(np.zeros(100), np.zeros(90))
    with pytest.raises(ValueError, match="^y must hold finite numbers only"):
        getattr(fitted, method)(np.zeros(100), np.r_[np.zeros(99), np.nan])


def test_the_python_api_docs_example_prints_what_the_docs_say(tmp_path, monkeypatch, capsys):
    """docs/python_api.md's identification example, run as written, prints the numbers shown under it."""
    doc = (Path(__file__).parents[2] / "docs" / "python_api.md").read_text()
    section = doc.split("## Identify a model from arrays", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    shown = section.split("```text\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "python_api.md", "exec"), {})
    assert capsys.readouterr().out == shown
    assert (tmp_path / "outputs" / "identify" / "plant_model.pt").is_file()
