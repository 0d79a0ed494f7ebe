"""Seeded excitation signals for the identification experiment (Section 3.2, Step 1).

Every generator returns a float array of length `n`, one value per sampling
period `Ts`: entry `k` is the input `u_k` held on `[t_k, t_{k+1})`. Random
generators draw only from the `numpy.random.Generator` they are given, so a
seed fixes the signal.

The default is `blocks`: alternating blocks of fast APRBS (holds of a few
samples; they excite the LC mode and identify the fast dynamics and the
discrete zero) and slow, low-passed APRBS (long holds, no overshoot; they walk
the output along its steady-state curve and so cover the input range the
reference needs). A plain APRBS tuned until the output spans the reference
covers too little of the input range, because the LC overshoot, not the
steady state, sets the output range (see DESIGN.md, Section 3 item 1).

Level bounds per scenario (`lo`, `hi`; see `LEVELS`): the paper scenario
(`r = 12 sin 30t`, `u` in `[-1, 1]`, needs `u` in about `[-0.32, 0.39]`) uses
`lo = -0.45, hi = 0.5`; the physical scenario (`r = 12 + 4 sin 30t`, `u` in
`[0, 1]`, needs `u` in about `[0.26, 0.51]`) uses `lo = 0.15, hi = 0.65`.
Both leave a margin of about 0.1 beyond the needed steady-state inputs.
"""

from __future__ import annotations

import logging
import math

import numpy as np

log = logging.getLogger(__name__)

KINDS = ("blocks", "aprbs", "white", "multisine", "chirp")

#: recommended `(lo, hi)` excitation levels per scenario (the buck converter)
LEVELS: dict[str, tuple[float, float]] = {"paper": (-0.45, 0.5), "physical": (0.15, 0.65)}

#: default record length [samples]: 2 s at Ts = 1e-4
DEFAULT_N = 20000
#: values of the (samples x frequencies) matrix a multisine evaluates at a time
MULTISINE_CHUNK = 1 << 20


def _check_n(n: int) -> int:
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer (got {n!r})")
    return int(n)


def _check_levels(lo: float, hi: float, what: str = "lo, hi") -> tuple[float, float]:
    lo, hi = float(lo), float(hi)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"{what} must be finite with lo < hi (got {lo}, {hi})")
    return lo, hi


def _check_holds(hold_min: int, hold_max: int, what: str = "hold") -> tuple[int, int]:
    if int(hold_min) != hold_min or int(hold_max) != hold_max or not 1 <= hold_min <= hold_max:
        raise ValueError(f"{what}_min, {what}_max must be integers with 1 <= min <= max (got {hold_min}, {hold_max})")
    return int(hold_min), int(hold_max)


def _check_Ts(Ts: float) -> float:
    if not float(Ts) > 0:
        raise ValueError(f"Ts must be > 0 (got {Ts})")
    return float(Ts)


def _rescale(s: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Affine map of `s` onto exactly `[lo, hi]` (its min to `lo`, its max to `hi`)."""
    s_min, s_max = float(s.min()), float(s.max())
    if s_max - s_min <= 0.0:
        return np.full(s.shape, 0.5 * (lo + hi))
    return lo + (s - s_min) * ((hi - lo) / (s_max - s_min))


def low_pass(s: np.ndarray, a: float, y0: float) -> np.ndarray:
    """The first-order low-pass `y_k = (1 - a) s_k + a y_{k-1}` from `y_{-1} = y0`, the recursion written out:
    the numbers of `scipy.signal.lfilter([1 - a], [1, -a], s, zi=[a * y0])[0]` to the last bit."""
    out, b, z = np.empty(len(s)), 1.0 - a, a * y0
    for k, x in enumerate(np.asarray(s, dtype=float).tolist()):
        out[k] = y = z + b * x
        z = a * y
    return out


def aprbs(rng: np.random.Generator, n: int, lo: float, hi: float, hold_min: int, hold_max: int) -> np.ndarray:
    """Amplitude-modulated PRBS: levels uniform in `[lo, hi]`, each held for a
    random integer number of samples in `[hold_min, hold_max]` (the last hold is
    cut at `n`)."""
    n = _check_n(n)
    lo, hi = _check_levels(lo, hi)
    hold_min, hold_max = _check_holds(hold_min, hold_max)
    # enough holds to fill n even if every hold is the shortest
    n_holds = n // hold_min + 1
    holds = rng.integers(hold_min, hold_max + 1, size=n_holds)
    n_holds = int(np.searchsorted(np.cumsum(holds), n)) + 1
    levels = rng.uniform(lo, hi, size=n_holds)
    # a hold longer than the record is cut to it before repeating (hold_max may exceed n by far)
    return np.repeat(levels, np.minimum(holds[:n_holds], n))[:n].astype(float)


def white_noise(rng: np.random.Generator, n: int, lo: float, hi: float) -> np.ndarray:
    """Uniform i.i.d. samples in `[lo, hi]`."""
    n = _check_n(n)
    lo, hi = _check_levels(lo, hi)
    return rng.uniform(lo, hi, size=n)


def multisine(
    rng: np.random.Generator,
    n: int,
    Ts: float,
    f_min: float,
    f_max: float,
    n_freqs: int,
    lo: float,
    hi: float,
    spacing: str = "log",
) -> np.ndarray:
    """Sum of `n_freqs` equal-amplitude sines at `spacing` ("log" or "linear")
    frequencies in `[f_min, f_max]` [Hz], random phases, mapped onto `[lo, hi]`."""
    n = _check_n(n)
    Ts = _check_Ts(Ts)
    lo, hi = _check_levels(lo, hi)
    nyquist = 0.5 / Ts
    if not 0 < f_min <= f_max < nyquist:
        raise ValueError(f"need 0 < f_min <= f_max < Nyquist = {nyquist:g} Hz (got f_min={f_min}, f_max={f_max})")
    if int(n_freqs) != n_freqs or n_freqs < 1:
        raise ValueError(f"n_freqs must be a positive integer (got {n_freqs})")
    if spacing == "log":
        freqs = np.geomspace(f_min, f_max, int(n_freqs))
    elif spacing == "linear":
        freqs = np.linspace(f_min, f_max, int(n_freqs))
    else:
        raise ValueError(f"spacing must be 'log' or 'linear' (got {spacing!r})")
    phases = rng.uniform(0.0, 2.0 * np.pi, size=freqs.size)
    t = np.arange(n) * Ts
    s = np.empty(n)
    rows = max(1, MULTISINE_CHUNK // freqs.size)  # (rows x frequencies) at a time, not the whole matrix
    for a in range(0, n, rows):
        s[a : a + rows] = np.sin(2.0 * np.pi * freqs[None, :] * t[a : a + rows, None] + phases[None, :]).sum(axis=1)
    return _rescale(s, lo, hi)


def chirp(n: int, Ts: float, f0: float, f1: float, lo: float, hi: float, method: str = "linear") -> np.ndarray:
    """Swept cosine from `f0` to `f1` [Hz] over the record (`scipy.signal.chirp`),
    `lo + (hi - lo) (1 + c) / 2`, so it lies in `[lo, hi]` and starts at `hi`."""
    n = _check_n(n)
    Ts = _check_Ts(Ts)
    lo, hi = _check_levels(lo, hi)
    nyquist = 0.5 / Ts
    if not (0 <= f0 < nyquist and 0 <= f1 < nyquist):
        raise ValueError(f"chirp frequencies must lie in [0, Nyquist = {nyquist:g} Hz) (got f0={f0}, f1={f1})")
    t = np.arange(n) * Ts
    t1 = max(t[-1], Ts)
    from scipy.signal import chirp as scipy_chirp  # scipy.signal on use: the configuration check reads KINDS

    c = scipy_chirp(t, f0=f0, t1=t1, f1=f1, method=method)
    return lo + (hi - lo) * 0.5 * (1.0 + c)


def blocks(
    rng: np.random.Generator,
    n: int = DEFAULT_N,
    Ts: float = 1e-4,
    lo: float = LEVELS["paper"][0],
    hi: float = LEVELS["paper"][1],
    block_s: float = 0.1,
    fast_hold_min: int = 1,
    fast_hold_max: int = 10,
    fast_amp: float | None = 0.1,
    slow_hold_min_s: float = 0.01,
    slow_hold_max_s: float = 0.04,
    lp_tau_s: float = 2e-3,
    first: str = "slow",
) -> np.ndarray:
    """The default excitation: alternating blocks of slow and fast APRBS, all in `[lo, hi]`.

    * slow blocks: APRBS with holds of `slow_hold_min_s..slow_hold_max_s` seconds
      and levels uniform in `[lo, hi]`, through the first-order low-pass
      `v_k = a v_{k-1} + (1 - a) s_k`, `a = exp(-Ts / lp_tau_s)`, started at the
      previous sample's value (no step at a block boundary). With holds of at
      least 5 filter time constants the output settles on its steady-state
      curve, so these blocks cover the input range the reference needs.
    * fast blocks: APRBS with holds of `fast_hold_min..fast_hold_max` samples.
      With `fast_amp` set, the levels are uniform in `[c - fast_amp, c + fast_amp]`
      intersected with `[lo, hi]`, around the operating point `c` where the
      previous block ended (uniform in `[lo, hi]` for a leading fast block;
      the interval is cut, not the levels clipped, so holds never merge): the fast dynamics are
      seen all along the range without driving the LC overshoot far beyond it.
      With `fast_amp=None` the levels are uniform in `[lo, hi]`.

    Blocks last `block_s` seconds (the last one is cut at `n`); the first is
    `first` ("slow" or "fast"). Durations are in seconds so the design keeps its
    physical meaning when `Ts` changes; the fast holds are in samples because
    they target the discrete-time dynamics (the LC ringing period is about 9
    samples at `Ts = 1e-4`). Choose `lo, hi` per scenario (`LEVELS`).
    """
    n = _check_n(n)
    Ts = _check_Ts(Ts)
    lo, hi = _check_levels(lo, hi)
    fast_hold_min, fast_hold_max = _check_holds(fast_hold_min, fast_hold_max, "fast_hold")
    if fast_amp is not None and not fast_amp > 0:
        raise ValueError(f"fast_amp must be > 0 or None (got {fast_amp})")
    if not 0 < slow_hold_min_s <= slow_hold_max_s:
        raise ValueError(f"need 0 < slow_hold_min_s <= slow_hold_max_s (got {slow_hold_min_s}, {slow_hold_max_s})")
    if not (block_s > 0 and lp_tau_s >= 0):
        raise ValueError(f"need block_s > 0 and lp_tau_s >= 0 (got {block_s}, {lp_tau_s})")
    if first not in ("slow", "fast"):
        raise ValueError(f"first must be 'slow' or 'fast' (got {first!r})")
    block_n = max(1, round(block_s / Ts))
    slow_min = max(1, round(slow_hold_min_s / Ts))
    slow_max = max(slow_min, round(slow_hold_max_s / Ts))
    a = math.exp(-Ts / lp_tau_s) if lp_tau_s > 0 else 0.0
    u = np.empty(n)
    slow = first == "slow"
    prev: float | None = None  # the value the previous block ended on
    for start in range(0, n, block_n):
        m = min(block_n, n - start)
        if slow:
            s = aprbs(rng, m, lo, hi, slow_min, slow_max)
            v0 = s[0] if prev is None else prev
            u[start : start + m] = low_pass(s, a, v0)
        elif fast_amp is None:
            u[start : start + m] = aprbs(rng, m, lo, hi, fast_hold_min, fast_hold_max)
        else:
            c = rng.uniform(lo, hi) if prev is None else prev
            u[start : start + m] = aprbs(
                rng, m, max(lo, c - fast_amp), min(hi, c + fast_amp), fast_hold_min, fast_hold_max
            )
        prev = float(u[start + m - 1])
        slow = not slow
    log.debug("blocks excitation: n=%d, %d-sample blocks, range [%.3f, %.3f]", n, block_n, u.min(), u.max())
    return u


def make(kind: str, rng: np.random.Generator, n: int, Ts: float, **params: float) -> np.ndarray:
    """Excitation of the given `kind` (one of `KINDS`); `params` go to its generator.

    `Ts` is passed to the generators that use it (blocks, multisine, chirp);
    `rng` is ignored by the deterministic chirp.
    """
    if kind == "blocks":
        return blocks(rng, n, Ts, **params)
    if kind == "aprbs":
        return aprbs(rng, n, **params)
    if kind == "white":
        return white_noise(rng, n, **params)
    if kind == "multisine":
        return multisine(rng, n, Ts, **params)
    if kind == "chirp":
        return chirp(n, Ts, **params)
    raise ValueError(f"unknown excitation kind {kind!r}; allowed: {', '.join(KINDS)}")
