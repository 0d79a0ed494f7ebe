import numpy as np
import pytest

from narmax_ctrl import excitation as ex

TS = 1e-4


def run_lengths(x: np.ndarray) -> np.ndarray:
    """Lengths of the runs of equal consecutive values."""
    change = np.flatnonzero(np.diff(x) != 0) + 1
    edges = np.concatenate([[0], change, [x.size]])
    return np.diff(edges)


def gen(kind: str, seed: int, n: int = 3000) -> np.ndarray:
    params = {
        "blocks": {},
        "aprbs": {"lo": -0.2, "hi": 0.3, "hold_min": 2, "hold_max": 7},
        "white": {"lo": -0.2, "hi": 0.3},
        "multisine": {"f_min": 5.0, "f_max": 500.0, "n_freqs": 8, "lo": -0.2, "hi": 0.3},
        "chirp": {"f0": 1.0, "f1": 200.0, "lo": -0.2, "hi": 0.3},
    }[kind]
    return ex.make(kind, np.random.default_rng(seed), n, TS, **params)


@pytest.mark.parametrize("kind", ["blocks", "aprbs", "white", "multisine"])
def test_seeded_reproducibility(kind):
    a, b, c = gen(kind, 7), gen(kind, 7), gen(kind, 8)
    assert a.shape == (3000,) and a.dtype == np.float64
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_chirp_is_deterministic():
    np.testing.assert_array_equal(gen("chirp", 1), gen("chirp", 2))


@pytest.mark.parametrize("kind", ["aprbs", "white", "multisine", "chirp"])
def test_bounds_respected(kind):
    x = gen(kind, 3, n=5000)
    assert x.min() >= -0.2 - 1e-12 and x.max() <= 0.3 + 1e-12
    # the signals use their range: within 5 % of each end
    assert x.min() < -0.2 + 0.025 and x.max() > 0.3 - 0.025


def test_multisine_hits_the_bounds_exactly():
    x = gen("multisine", 0)
    assert x.min() == pytest.approx(-0.2, abs=1e-12) and x.max() == pytest.approx(0.3, abs=1e-12)


def test_multisine_spectrum_at_the_chosen_frequencies():
    n, f = 10000, np.array([10.0, 100.0, 1000.0])  # 1 s record: integer cycles, exact FFT bins
    x = ex.multisine(np.random.default_rng(0), n, TS, 10.0, 1000.0, 3, -1.0, 1.0, spacing="log")
    spec = np.abs(np.fft.rfft(x - x.mean()))
    freqs = np.fft.rfftfreq(n, TS)
    top = np.sort(freqs[np.argsort(spec)[-3:]])
    np.testing.assert_allclose(top, f)
    lin = ex.multisine(np.random.default_rng(0), n, TS, 10.0, 30.0, 3, -1.0, 1.0, spacing="linear")
    spec = np.abs(np.fft.rfft(lin - lin.mean()))
    np.testing.assert_allclose(np.sort(freqs[np.argsort(spec)[-3:]]), [10.0, 20.0, 30.0])


def test_chirp_matches_its_definition():
    n, f0, f1 = 2001, 10.0, 50.0
    x = ex.chirp(n, TS, f0, f1, 1.0, 3.0)
    t = np.arange(n) * TS
    T = t[-1]
    # linear chirp: phase 2 pi (f0 t + (f1 - f0) t^2 / (2 T)); mapped [-1, 1] -> [1, 3]
    expected = 2.0 + np.cos(2 * np.pi * (f0 * t + 0.5 * (f1 - f0) * t**2 / T))
    np.testing.assert_allclose(x, expected, atol=1e-9)
    assert x[0] == pytest.approx(3.0)


def test_aprbs_hold_lengths_and_levels():
    x = ex.aprbs(np.random.default_rng(1), 5000, 1.0, 2.0, 3, 9)
    runs = run_lengths(x)[:-1]  # the last hold may be cut by n
    assert runs.min() >= 3 and runs.max() <= 9
    assert set(runs) == set(range(3, 10))  # every allowed hold length occurs
    assert x.min() >= 1.0 and x.max() <= 2.0
    assert run_lengths(x)[-1] <= 9


def test_aprbs_single_hold_length():
    x = ex.aprbs(np.random.default_rng(0), 100, 0.0, 1.0, 4, 4)
    runs = run_lengths(x)
    assert np.all(runs == 4) and runs.size == 25


def test_white_noise_is_uniform_iid():
    x = ex.white_noise(np.random.default_rng(0), 40000, -1.0, 1.0)
    assert x.mean() == pytest.approx(0.0, abs=0.02)
    assert x.var() == pytest.approx(1.0 / 3.0, rel=0.03)  # variance of U(-1, 1)
    assert abs(np.corrcoef(x[:-1], x[1:])[0, 1]) < 0.02


def test_blocks_structure():
    n, block = 4000, 1000
    x = ex.blocks(np.random.default_rng(5), n, TS, lo=-0.45, hi=0.5, block_s=0.1)
    assert x.shape == (n,) and x.min() >= -0.45 and x.max() <= 0.5
    slow, fast = x[:block], x[block : 2 * block]
    # slow block: first-order low-pass of held levels, so steps are small and the
    # signal changes on most samples; fast block: held levels of 1..10 samples
    assert np.abs(np.diff(slow)).max() < 0.95 * (1 - np.exp(-TS / 2e-3)) + 1e-12
    fast_runs = run_lengths(fast)[1:-1]
    assert fast_runs.max() <= 10 and np.median(fast_runs) <= 6
    # fast levels stay within fast_amp of where the slow block ended
    assert np.all(np.abs(fast - slow[-1]) <= 0.1 + 1e-12)
    assert np.abs(np.diff(x[2 * block - 1 : 2 * block + 1])).max() < 0.1  # no step into the next slow block


def test_blocks_slow_part_is_low_passed_aprbs():
    # a record shorter than one block is a single slow block: APRBS (holds 0.01..0.04 s
    # = 100..400 samples) through v_k = a v_{k-1} + (1 - a) s_k, started at s_0
    n, tau = 2000, 1e-3
    x = ex.blocks(np.random.default_rng(2), n, TS, lo=0.0, hi=1.0, block_s=1.0, lp_tau_s=tau)
    s = ex.aprbs(np.random.default_rng(2), n, 0.0, 1.0, 100, 400)
    a = np.exp(-TS / tau)
    v, expected = s[0], np.empty(n)
    for k in range(n):
        v = a * v + (1 - a) * s[k]
        expected[k] = v
    np.testing.assert_allclose(x, expected, atol=1e-12)
    # holds >= 10 filter constants: the signal settles on each level before the next
    ends = np.flatnonzero(np.diff(s))
    np.testing.assert_allclose(x[ends], s[ends], atol=1e-4)


def test_blocks_full_range_fast_levels():
    x = ex.blocks(np.random.default_rng(0), 20000, TS, lo=0.0, hi=1.0, fast_amp=None, first="fast")
    fast = x[:1000]
    assert fast.min() < 0.05 and fast.max() > 0.95


def test_make_unknown_kind():
    with pytest.raises(ValueError, match=r"unknown excitation kind 'prbs'.*blocks, aprbs, white, multisine, chirp"):
        ex.make("prbs", np.random.default_rng(0), 10, TS)


@pytest.mark.parametrize(
    "call",
    [
        lambda r: ex.aprbs(r, 10, 1.0, 0.0, 1, 2),
        lambda r: ex.aprbs(r, 10, 0.0, 1.0, 0, 2),
        lambda r: ex.aprbs(r, 10, 0.0, 1.0, 3, 2),
        lambda r: ex.aprbs(r, 0, 0.0, 1.0, 1, 2),
        lambda r: ex.multisine(r, 10, TS, 1.0, 6000.0, 3, 0.0, 1.0),
        lambda r: ex.multisine(r, 10, TS, 1.0, 10.0, 3, 0.0, 1.0, spacing="cubic"),
        lambda r: ex.chirp(10, TS, 1.0, 5001.0, 0.0, 1.0),
        lambda r: ex.blocks(r, 10, TS, first="middle"),
        lambda r: ex.blocks(r, 10, TS, fast_amp=0.0),
    ],
)
def test_invalid_arguments(call):
    with pytest.raises(ValueError):
        call(np.random.default_rng(0))


@pytest.mark.parametrize("a", [0.0, 0.3, 0.9987, 1.0 - 1e-9])
def test_low_pass_is_lfilter_to_the_last_bit(a):
    """The written-out first-order recursion of the slow blocks gives `scipy.signal.lfilter`'s numbers exactly."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(3)
    for scale in (1e-3, 1.0, 1e3):
        s, y0 = scale * rng.uniform(-1.0, 1.0, 2500), float(rng.uniform(-1.0, 1.0))
        assert np.array_equal(ex.low_pass(s, a, y0), lfilter([1.0 - a], [1.0, -a], s, zi=[a * y0])[0])
    assert ex.low_pass(np.array([]), a, 0.5).shape == (0,)
