"""`plants.guard.Guarded`: a plant's values pass through unchanged when usable; anything else is a `PlantError`
that names the class and method."""

import math

import numpy as np
import pytest

from narmax_ctrl.plants import Plant, SimResult
from narmax_ctrl.plants.guard import Guarded, PlantError


class Echo(Plant):
    """Returns from `step` and `state` whatever it is given to return."""

    state_names = ("a", "b")

    def __init__(self, out=1.0, state=(1.0, 2.0), steady=None) -> None:
        super().__init__(0.1)
        self.out, self.x, self.steady, self.k = out, state, steady, 0

    def reset(self) -> float:
        self.k = 0
        return 0.0

    def step(self, u: float):
        self.k += 1
        return self.out

    @property
    def t(self) -> float:
        return self.k * self.Ts

    @property
    def state(self):
        return self.x

    def steady_input(self, y):
        if self.steady is None:
            raise NotImplementedError
        return self.steady


GOOD_OUTPUTS = [1.0, 3, np.float64(2.5), np.float32(1.5), np.int64(-4), -0.0]
BAD_OUTPUTS = [
    (None, "returned None, not one real number"),
    ("1.0", "returned '1.0', not one real number"),
    ([1.0], "returned [1.0], not one real number"),
    (np.array([1.0, 2.0]), "returned an array of shape (2,), not one real number"),
    (np.array(1.0), "returned an array of shape (), not one real number"),
    (1 + 2j, "returned (1+2j), not one real number"),
    (True, "returned True, not one real number"),
    (math.nan, "returned a non-finite output y = nan"),
    (-math.inf, "returned a non-finite output y = -inf"),
    (np.float32("nan"), "returned a non-finite output y = nan"),
]


@pytest.mark.parametrize("value", GOOD_OUTPUTS, ids=repr)
def test_a_real_number_passes_as_a_float(value):
    y = Guarded(Echo(out=value)).step(0.5)
    assert type(y) is float and y == float(value)


@pytest.mark.parametrize("value,words", BAD_OUTPUTS, ids=[w for _, w in BAD_OUTPUTS])
def test_an_unusable_output_names_the_class_and_method(value, words):
    with pytest.raises(PlantError, match=r"^plant Echo\.step ") as info:
        Guarded(Echo(out=value), during=", in a test").step(0.5)
    assert words in str(info.value) and str(info.value).endswith(", in a test")


@pytest.mark.parametrize(
    "state,words",
    [(None, "returned None, not a sequence of numbers"), ((1.0,), "returned 1 values where its state_names"),
     ((1.0, math.inf), "not finite numbers"), (("a", 1.0), "not finite numbers"), ((1.0, 2.0, 3.0), "3 values")],
)  # fmt: skip
def test_an_unusable_state_is_refused(state, words):
    with pytest.raises(PlantError, match=r"^plant Echo\.state returned ") as info:
        _ = Guarded(Echo(state=state)).state
    assert words in str(info.value)


def test_a_state_of_numpy_numbers_or_a_list_passes_as_floats():
    assert Guarded(Echo(state=[np.float32(1.5), 2])).state == (1.5, 2.0)
    assert Guarded(Echo(state=(1.0, 2.0))).state == (1.0, 2.0)


def test_a_plant_without_state_names_keeps_the_length_reset_leaves():
    plant = Echo(state=(1.0, 2.0, 3.0))
    plant.state_names = ()
    g = Guarded(plant)
    g.reset()
    assert g.state == (1.0, 2.0, 3.0)
    plant.x = (1.0,)
    with pytest.raises(PlantError, match="1 values where after reset gave 3"):
        _ = g.state


class Raising(Echo):
    def step(self, u: float):
        return self.helper(u)

    def helper(self, u: float):
        raise ZeroDivisionError("division by zero")


def test_an_exception_names_the_innermost_method_of_the_plant_and_its_line():
    with pytest.raises(PlantError) as info:
        Guarded(Raising()).step(0.5)
    msg = str(info.value)
    assert msg.startswith("plant Raising.helper raised ZeroDivisionError: division by zero (test_guard.py:")
    assert isinstance(info.value.__cause__, ZeroDivisionError)


def test_the_interface_simulate_runs_on_the_checked_step():
    g = Guarded(Echo(out=None))
    with pytest.raises(PlantError, match=r"^plant Echo\.step returned None"):
        g.simulate(np.zeros(3))
    res = Guarded(Echo(out=2.0)).simulate(np.zeros(4))
    assert res.y.tolist() == [2.0] * 4 and res.x.shape == (4, 2)


class OwnSimulate(Echo):
    def simulate(self, u_sequence, reset=True):
        n = len(u_sequence)
        y = np.full(n, self.out, dtype=object)
        return SimResult(t=np.arange(n) * self.Ts, u=np.asarray(u_sequence), y=y, x=np.zeros((n, 2)))


@pytest.mark.parametrize(
    "out,words", [("x", "outputs an array of shape (3,), not numbers"), (math.nan, "y = nan at sample 0 of 3")]
)
def test_a_plants_own_simulate_is_checked_on_its_result(out, words):
    with pytest.raises(PlantError, match=r"^plant OwnSimulate\.simulate returned ") as info:
        Guarded(OwnSimulate(out=out)).simulate(np.zeros(3))
    assert words in str(info.value)


def test_steady_input_keeps_not_implemented_and_checks_the_shape():
    with pytest.raises(NotImplementedError):
        Guarded(Echo()).steady_input(np.zeros(3))
    assert Guarded(Echo(steady=[0.1, 0.2])).steady_input(np.zeros(2)).tolist() == [0.1, 0.2]
    with pytest.raises(PlantError, match=r"steady_input returned shape \(2,\) for outputs of shape \(3,\)"):
        Guarded(Echo(steady=[0.1, 0.2])).steady_input(np.zeros(3))


def test_a_guarded_plant_is_not_guarded_twice():
    inner = Echo(out=None)
    with pytest.raises(PlantError, match=r"^plant Echo\.step returned None"):
        Guarded(Guarded(inner)).step(0.0)
