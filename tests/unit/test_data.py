import re

import numpy as np
import pytest
import torch

from narmax_ctrl import excitation as ex
from narmax_ctrl.data import (
    DataCoverageError,
    Lags,
    check_excitation,
    collect,
    excitation_report,
    inverse_pairs,
    make_loader,
    regressors,
    shuffled_batches,
    split,
)
from narmax_ctrl.plants.buck import BuckConverter
from narmax_ctrl.signals import Sine

TS = 1e-4
N = ex.DEFAULT_N


# -- regressors and pairs ---------------------------------------------------------------------


def test_lags_defaults_and_validation():
    lags = Lags()
    assert lags.u == (0, 1, 3) and lags.y == (1, 2)
    assert lags.max_lag == 3
    assert Lags(u=[0, 2], y=[1]).u == (0, 2)  # lists from a config are stored as tuples
    assert Lags(u=(0,), y=()).max_lag == 0
    for bad in [dict(u=(-1, 0)), dict(y=(0, 1)), dict(u=(0, 0)), dict(y=(1, 1)), dict(u=()), dict(u=(0.5,)), dict(u=3)]:
        with pytest.raises(ValueError, match="Lags"):
            Lags(**bad)
    with pytest.raises(ValueError, match="Lags.y"):
        Lags(y=(True,))


def test_regressors_by_hand():
    u = np.arange(8.0)  # u_k = k
    y = 100.0 + np.arange(8.0)  # y_k = 100 + k
    X, target, k = regressors(u, y, Lags(), S_u=2.0, S_y=0.5)
    np.testing.assert_array_equal(k, [3, 4, 5, 6, 7])
    # row for k = 3: [2 u_3, 2 u_2, 2 u_0, 0.5 y_2, 0.5 y_1]
    np.testing.assert_array_equal(X[0], [6.0, 4.0, 0.0, 51.0, 50.5])
    expected = np.array([[2 * kk, 2 * (kk - 1), 2 * (kk - 3), 0.5 * (99 + kk), 0.5 * (98 + kk)] for kk in range(3, 8)])
    np.testing.assert_array_equal(X, expected)
    np.testing.assert_array_equal(target, 100.0 + np.arange(3, 8))  # unscaled y_k


def test_regressors_follow_lag_order_and_default_scalers():
    u, y = np.arange(6.0), 24.0 * np.arange(6.0)
    X, target, k = regressors(u, y, Lags(u=(2, 0), y=(3,)))
    np.testing.assert_array_equal(k, [3, 4, 5])
    # u columns in the listed order (u_{k-2}, u_k), S_u = 1; then S_y y_{k-3} with S_y = 1/24
    np.testing.assert_allclose(X, [[1, 3, 0], [2, 4, 1], [3, 5, 2]])
    np.testing.assert_array_equal(target, [72.0, 96.0, 120.0])


def test_regressors_errors():
    with pytest.raises(ValueError, match="max_lag"):
        regressors(np.zeros(3), np.zeros(3), Lags())
    with pytest.raises(ValueError, match="equal length"):
        regressors(np.zeros(5), np.zeros(6))


def test_inverse_pairs_by_hand():
    u = np.arange(7.0)
    y = 100.0 + np.arange(7.0)
    D, target, k = inverse_pairs(u, y, p=2, q=3, S_u=2.0, S_y=0.5)
    np.testing.assert_array_equal(k, [3, 4, 5, 6])
    # d_3 = [0.5 y_3, 0.5 y_2, 0.5 y_1, 2 u_2, 2 u_1, 2 u_0]
    np.testing.assert_array_equal(D[0], [51.5, 51.0, 50.5, 4.0, 2.0, 0.0])
    expected = np.array([[0.5 * (100 + kk - j) for j in range(3)] + [2.0 * (kk - i) for i in (1, 2, 3)] for kk in k])
    np.testing.assert_array_equal(D, expected)
    np.testing.assert_array_equal(target, u[3:])  # unscaled u_k


def test_inverse_pairs_shapes_and_errors():
    D, _, k = inverse_pairs(np.arange(10.0), np.arange(10.0), p=4, q=1)
    assert D.shape == (6, 6) and k[0] == 4
    D, _, k = inverse_pairs(np.arange(5.0), np.arange(5.0), p=0, q=0)
    assert D.shape == (5, 1) and k[0] == 0
    with pytest.raises(ValueError, match="q must be"):
        inverse_pairs(np.zeros(5), np.zeros(5), q=-1)
    with pytest.raises(ValueError, match="need more"):
        inverse_pairs(np.zeros(3), np.zeros(3), p=2, q=3)


# -- split and loader ----------------------------------------------------------------------------


def test_split_contiguous_and_ordered():
    tr, va, te = split(1000)
    assert (tr, va, te) == (slice(0, 600), slice(600, 800), slice(800, 1000))
    idx = np.arange(1001)
    parts = [idx[s] for s in split(1001, (0.5, 0.25, 0.25))]
    np.testing.assert_array_equal(np.concatenate(parts), idx)  # every row once, in time order
    assert all(p.size > 0 for p in parts)


@pytest.mark.parametrize("fractions", [(0.6, 0.2), (0.6, 0.5, 0.2), (0.8, 0.3, -0.1), (1.0, 0.0, 0.0)])
def test_split_rejects_bad_fractions(fractions):
    with pytest.raises(ValueError, match="fractions"):
        split(100, fractions)


def test_split_rejects_empty_parts():
    with pytest.raises(ValueError, match="empty"):
        split(4, (0.9, 0.05, 0.05))


def _epoch(loader):
    return torch.cat([yb for _, yb in loader]).numpy()


def test_loader_seeded_shuffle_covers_every_sample():
    n = 100
    X = np.stack([np.arange(n), -np.arange(n)], axis=1).astype(float)
    Y = np.arange(n, dtype=float)
    a, b, c = make_loader(X, Y, 16, seed=3), make_loader(X, Y, 16, seed=3), make_loader(X, Y, 16, seed=4)
    xb, yb = next(iter(a))
    assert xb.dtype == torch.float32 and xb.shape == (16, 2) and yb.shape == (16,)
    a = make_loader(X, Y, 16, seed=3)
    ea, eb, ec = _epoch(a), _epoch(b), _epoch(c)
    np.testing.assert_array_equal(ea, eb)  # same seed, same order
    assert not np.array_equal(ea, ec)  # other seed, other order
    assert not np.array_equal(ea, Y)  # shuffled
    np.testing.assert_array_equal(np.sort(ea), Y)  # every pair exactly once per epoch
    ea2 = _epoch(a)  # the next epoch is a new permutation, still complete
    assert not np.array_equal(ea, ea2)
    np.testing.assert_array_equal(np.sort(ea2), Y)
    for xb, yb in a:  # rows stay paired
        np.testing.assert_array_equal(xb[:, 0].numpy(), yb.numpy())


def test_shuffled_batches_are_those_of_a_shuffling_data_loader():
    """Three epochs of `shuffled_batches` equal those of `DataLoader(TensorDataset, shuffle=True)` with the same
    seeded generator, batch by batch and tensor by tensor (a last, shorter batch included)."""
    from torch.utils.data import DataLoader, TensorDataset

    g = torch.Generator().manual_seed(1)
    tensors = (torch.randn(103, 4, generator=g), torch.randn(103, generator=g), torch.arange(103))
    ours = shuffled_batches(tensors, 16, seed=5)
    ref = DataLoader(TensorDataset(*tensors), batch_size=16, shuffle=True, generator=torch.Generator().manual_seed(5))
    for _ in range(3):
        got, want = list(ours), list(ref)
        assert len(got) == len(want) == 7
        assert all(torch.equal(a, b) for bg, bw in zip(got, want, strict=True) for a, b in zip(bg, bw, strict=True))


def test_loader_dtype_and_errors():
    loader = make_loader(np.zeros((4, 2)), np.zeros((4, 1)), 2, seed=0, dtype=torch.float64)
    xb, yb = next(iter(loader))
    assert xb.dtype == torch.float64 and yb.shape == (2, 1)
    with pytest.raises(ValueError, match="same"):
        make_loader(np.zeros((4, 2)), np.zeros(3), 2, seed=0)
    with pytest.raises(ValueError, match="batch_size"):
        make_loader(np.zeros((4, 2)), np.zeros(4), 0, seed=0)


# -- condition (27) and coverage: synthetic data ---------------------------------------------------


def _sine_case():
    r = 12.0 * np.sin(np.linspace(0, 2 * np.pi, 201))  # holds +/-12 exactly
    u_needed = 0.03 * r  # stand-in for steady_input: u in [-0.36, 0.36]
    return r, u_needed


def test_check_passes_and_reports_margins():
    r, u_needed = _sine_case()
    u = np.linspace(-0.4, 0.4, 50)
    y = np.linspace(-11.0, 12.5, 50)  # min y within tol (5 % of 24 V = 1.2 V) of min r
    rep = check_excitation(u, y, r, u_needed, (-1.0, 1.0))
    assert rep.ok and rep.y_tol == pytest.approx(1.2, rel=1e-3)
    assert rep.y_range == (-11.0, 12.5) and rep.u_range == (-0.4, 0.4)
    assert rep.margins["y_max"] == pytest.approx(12.5 - (12.0 - 1.2), rel=1e-3)
    assert rep.margins["y_min"] == pytest.approx(-12.0 + 1.2 + 11.0, rel=1e-3)
    assert rep.margins["u_max_cover"] == pytest.approx(0.04, rel=1e-3)
    assert rep.as_dict()["ok"] is True


def test_check_y_bounds_name_the_level_to_change():
    r, u_needed = _sine_case()
    u = np.linspace(-0.4, 0.4, 50)
    with pytest.raises(
        DataCoverageError, match=r"max y = 10.2 V is below max r = 12 V.*`offline\.excitation\.hi`"
    ) as err:
        check_excitation(u, np.linspace(-12, 10.2, 50), r, u_needed, (-1.0, 1.0))
    assert "short by 0.6 V" in str(err.value) and "min y" not in str(err.value)
    assert err.value.report.margins["y_max"] == pytest.approx(-0.6, rel=1e-3)
    with pytest.raises(DataCoverageError, match=r"min y = -10.5 V is above min r = -12 V.*`offline.excitation.lo`"):
        check_excitation(u, np.linspace(-10.5, 12, 50), r, u_needed, (-1.0, 1.0))
    # an absolute tolerance replaces the fraction
    check_excitation(u, np.linspace(-10.5, 12, 50), r, u_needed, (-1.0, 1.0), y_tol=2.0)


def test_check_u_bounds():
    r, u_needed = _sine_case()
    y = np.linspace(-13, 13, 50)
    with pytest.raises(DataCoverageError, match=r"max u = 1.2 exceeds the upper input bound u_U = 1 by 0.2"):
        check_excitation(np.linspace(-0.5, 1.2, 50), y, r, u_needed, (-1.0, 1.0))
    with pytest.raises(DataCoverageError, match=r"min u = -0.5 is below the lower input bound u_L = 0") as err:
        check_excitation(np.linspace(-0.5, 0.5, 50), y, r, 0.03 * r + 0.4, (0.0, 1.0))
    assert "`offline.excitation.lo`" in str(err.value)
    # data exactly at the bounds are inside
    check_excitation(np.linspace(-1.0, 1.0, 50), y, r, u_needed, (-1.0, 1.0))


def test_check_coverage_and_reachability():
    r, u_needed = _sine_case()
    y = np.linspace(-13, 13, 50)
    with pytest.raises(DataCoverageError, match=r"input coverage: data max u = 0.3 is below .* 0.36") as err:
        check_excitation(np.linspace(-0.4, 0.3, 50), y, r, u_needed, (-1.0, 1.0))
    assert "min u" not in str(err.value)
    check_excitation(np.linspace(-0.4, 0.3, 50), y, r, u_needed, (-1.0, 1.0), u_tol=0.07)
    with pytest.raises(DataCoverageError, match=r"reachability: the reference needs u down to -0.36.*u_L = 0"):
        check_excitation(np.linspace(0.0, 0.4, 50), y, r, u_needed, (0.0, 1.0))
    rep = excitation_report(np.linspace(0.0, 0.4, 50), y, r, u_needed, (0.0, 1.0))
    assert not rep.ok and len(rep.failures) == 2  # coverage of min u, and reachability


def test_check_non_finite_data():
    r, u_needed = _sine_case()
    y = np.linspace(-13, 13, 50)
    y[10] = np.nan
    with pytest.raises(DataCoverageError, match="non-finite"):
        check_excitation(np.linspace(-0.4, 0.4, 50), y, r, u_needed, (-1.0, 1.0))


# -- the buck converter: default excitation vs a plain APRBS ------------------------------------------


def _scenario(name):
    t = (np.arange(N) + 1) * TS  # r_k = r(t_{k+1})
    if name == "paper":
        return Sine(12.0, 30.0)(t), (-1.0, 1.0)
    return Sine(4.0, 30.0, 12.0)(t), (0.0, 1.0)


@pytest.mark.parametrize("scenario", ["paper", "physical"])
def test_default_blocks_pass_on_the_full_plant(scenario):
    plant = BuckConverter(Ts=TS)  # uncertainty and delay on
    r, bounds = _scenario(scenario)
    lo, hi = ex.LEVELS[scenario]
    u, y = collect(plant, ex.make("blocks", np.random.default_rng(0), N, TS, lo=lo, hi=hi))
    assert u.shape == y.shape == (N,)
    rep = check_excitation(u, y, r, plant.steady_input(r), bounds)
    assert rep.u_range[0] >= lo and rep.u_range[1] <= hi
    # the needed steady-state inputs are well inside, not just at the edge
    assert rep.margins["u_max_cover"] > 0.05 and rep.margins["u_min_cover"] > 0.05


def test_paper_levels_violate_the_physical_input_bounds():
    plant = BuckConverter(Ts=TS)
    r, bounds = _scenario("physical")
    u, y = collect(plant, ex.blocks(np.random.default_rng(0), N, TS, *ex.LEVELS["paper"]))
    with pytest.raises(DataCoverageError, match=r"min u = -0.45 is below the lower input bound u_L = 0 by 0.45") as err:
        check_excitation(u, y, r, plant.steady_input(r), bounds)
    assert "raise `offline.excitation.lo` to at least 0" in str(err.value)


def test_collect_is_from_rest():
    u0 = ex.aprbs(np.random.default_rng(0), 200, 0.0, 0.5, 1, 10)
    fresh = BuckConverter(Ts=TS)
    _, y_ref = collect(fresh, u0)
    used = BuckConverter(Ts=TS)
    used.simulate(np.full(300, 0.5))  # leave it excited, 30 ms in
    u, y = collect(used, u0)
    np.testing.assert_array_equal(u, u0)
    np.testing.assert_array_equal(y, y_ref)
    np.testing.assert_array_equal(y, fresh.simulate(u0).y)


def test_plain_aprbs_sized_to_the_output_fails_coverage():
    plant = BuckConverter(Ts=TS)
    r, bounds = _scenario("paper")
    # a plain APRBS whose output spans about +/-12 V (passes the y part of condition (27)) ...
    u, y = collect(plant, ex.aprbs(np.random.default_rng(0), N, -0.13, 0.26, 1, 50))
    with pytest.raises(DataCoverageError) as err:
        check_excitation(u, y, r, plant.steady_input(r), bounds)
    msg = str(err.value)
    # ... but covers too little of the input range the reference needs
    assert re.search(r"input coverage: data max u = 0\.2[56]\d* is below .* needs, 0\.38", msg)
    assert re.search(r"input coverage: data min u = -0\.1[23]\d* is above .* needs, -0\.32", msg)
    assert "`offline.excitation.hi`" in msg and "'blocks'" in msg
    assert "max y" not in msg and "min y" not in msg
    rep = err.value.report
    assert rep.y_range[0] < -10.8 and rep.y_range[1] > 10.8
    assert rep.u_needed_range == pytest.approx((-0.32, 0.386), abs=0.005)
