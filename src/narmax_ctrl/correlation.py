"""The correlation tests of Billings & Voon on a model's residuals, their chance limits and their figure.

The correlation tests (S. A. Billings and W. S. F. Voon, "Correlation based model validity tests for
non-linear models", Int. J. Control 44(1), 1986) ask whether the residuals of a model still hold
anything that the input or the past residuals can predict. For a valid model every normalised
correlation below is zero apart from sampling noise, i.e. inside +/- 1.96 / sqrt(N) (95 %):

| key        | correlation                                          | lags              |
| ---------- | ---------------------------------------------------- | ----------------- |
| `phi_ee`   | e_k with e_{k-tau} (must be 1 at tau = 0 only)       | 0 .. max_lag      |
| `phi_ue`   | e_k with u_{k-tau}                                   | -max_lag .. max_lag |
| `phi_e_eu` | e_k with (e u)_{k-1-tau}                             | 0 .. max_lag      |
| `phi_u2e`  | e_k with (u^2)'_{k-tau}                              | -max_lag .. max_lag |
| `phi_u2e2` | (e^2)'_k with (u^2)'_{k-tau}                         | -max_lag .. max_lag |

The tests with the input hold "for all tau" in Billings & Voon, so negative lags (the residual leading
the input, as feedback would make it) are included. Every signal has its mean removed before use;
`(u^2)'` is the square of the mean-removed input with its own mean removed (so that it tests for a
quadratic term, not a second copy of the linear one), `(e^2)'` likewise, and `e u` is the product of
the mean-removed signals, mean removed.
"""

from __future__ import annotations

import logging
import math
from statistics import NormalDist
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from scipy.linalg import toeplitz

from .figure_layout import Margins, fix_layout

__all__ = [
    "BAND_Z",
    "CHANCE_LEVEL",
    "DEFAULT_MAX_LAG",
    "MIN_FRACTION_INSIDE",
    "NULL_DRAWS",
    "P_OUTSIDE",
    "SPIKE_LEVEL",
    "TESTS",
    "chance_limit",
    "correlated_limits",
    "correlation_figure",
    "correlation_tests",
    "spike_band",
]

log = logging.getLogger(__name__)

#: Normal quantile of the two-sided 95 % band: values inside +/- BAND_Z / sqrt(N) are "zero".
BAND_Z = 1.96
DEFAULT_MAX_LAG = 20
#: Probability that one value of white residuals falls outside the band.
P_OUTSIDE = 0.05
#: `chance_limit`: the most values outside the band that white residuals reach with this probability.
#: With SPIKE_LEVEL, each test fails white residuals at most 1 % of the time (0.5 % per criterion), so
#: that the five together do at most 5 %: the verdict `passed` is one test at the 5 % level (Bonferroni
#: over the five). At 0.95 / 0.01 a valid model failed one test or more 19 % of the time on the
#: project's identification input and 11 % on a white one.
CHANCE_LEVEL = 0.995
#: False-alarm probability, per test, of the spike band: the band that none of a test's m values of white
#: residuals crosses with probability 1 - SPIKE_LEVEL (two-sided, Bonferroni over the m values).
SPIKE_LEVEL = 0.005
#: Draws of the Gaussian null that sets the limits of the tests with the input (`correlated_limits`); its
#: generator is seeded (`NULL_SEED`), so a verdict is reproducible.
NULL_DRAWS = 4000
NULL_SEED = 0
#: The fraction rule reported as `passed_fraction_rule`: at least this fraction of the values inside the band.
MIN_FRACTION_INSIDE = 0.95
#: The tests, in report and figure order, with a label for the figure.
TESTS: dict[str, str] = {
    "phi_ee": r"$\phi_{ee}(\tau)$",
    "phi_ue": r"$\phi_{ue}(\tau)$",
    "phi_e_eu": r"$\phi_{e(eu)}(\tau)$",
    "phi_u2e": r"$\phi_{u^{2\prime}e}(\tau)$",
    "phi_u2e2": r"$\phi_{u^{2\prime}e^2}(\tau)$",
}
_FIGURE_WIDTH_IN = 7.0
_PANEL_HEIGHT_IN = 1.9


def _centred(x: np.ndarray) -> np.ndarray:
    return x - x.mean()


def _xcorr(a: np.ndarray, b: np.ndarray, lags: np.ndarray) -> np.ndarray:
    """Normalised cross-correlation `sum_k a_k b_{k-tau} / sqrt(sum a^2 sum b^2)` for each tau in `lags`.

    `a` and `b` are used as given (already centred); the sum runs over the overlapping samples and the
    normalisation over all of them (the usual biased estimate).
    """
    n = a.size
    scale = math.sqrt(float(np.dot(a, a)) * float(np.dot(b, b)))
    if scale == 0.0:
        raise ValueError("a correlated signal is constant (all zero after removing its mean)")
    out = np.empty(lags.size)
    for i, tau in enumerate(lags):
        tau = int(tau)
        if abs(tau) >= n:
            out[i] = 0.0
        elif tau >= 0:
            out[i] = np.dot(a[tau:], b[: n - tau])
        else:
            out[i] = np.dot(a[: n + tau], b[-tau:])
    return out / scale


def chance_limit(m: int, p: float = P_OUTSIDE, level: float = CHANCE_LEVEL) -> int:
    """Smallest k with P(X <= k) >= level for X ~ Binomial(m, p): how many of m values of white residuals
    may fall outside the band by chance (at that level)."""
    total = 0.0
    for k in range(m + 1):
        total += math.comb(m, k) * p**k * (1.0 - p) ** (m - k)
        if total >= level:
            return k
    return m


def spike_band(m: int, n: int, level: float = SPIKE_LEVEL) -> float:
    """The band that none of m correlation values of white residuals (N = n) crosses with probability 1 - level."""
    return NormalDist().inv_cdf(1.0 - level / (2.0 * m)) / math.sqrt(n)


def correlated_limits(
    x: np.ndarray, lags: np.ndarray, n: int, draws: int = NULL_DRAWS, seed: int = NULL_SEED
) -> tuple[int, float]:
    """`(count limit, spike limit)` of a test that correlates white residuals with the centred signal `x`.

    Under the null (residuals white and independent of `x`) the normalised correlations at the
    contiguous `lags` are, for large `n`, Gaussian with covariance `rho_x(tau_i - tau_j) / n` (Bartlett's
    formula with one white series), `rho_x` being the autocorrelation of `x`. The limits are the
    `CHANCE_LEVEL` quantile of how many values fall outside the band and the `1 - SPIKE_LEVEL` quantile
    of the largest |value|, over `draws` seeded draws of that Gaussian. For a white `x` (`rho_x` the
    identity) they tend to `chance_limit` and `spike_band`; for a slow input, whose correlations at
    neighbouring lags move together, more values may be outside at once (a valid model of a record with
    held input levels would otherwise fail about one test in ten).
    """
    m = int(lags.max() - lags.min()) + 1
    cov = toeplitz(_xcorr(x, x, np.arange(m))) / n  # a biased autocorrelation: positive semi-definite
    w, q = np.linalg.eigh(cov)
    z = np.random.default_rng(seed).standard_normal((draws, m)) @ (q * np.sqrt(np.clip(w, 0.0, None))).T
    a = np.abs(z[:, lags - lags.min()])
    count = int(np.quantile((a > BAND_Z / math.sqrt(n)).sum(1), CHANCE_LEVEL, method="higher"))
    return count, float(np.quantile(a.max(1), 1.0 - SPIKE_LEVEL))


def correlation_tests(
    u: np.ndarray,
    e: np.ndarray,
    max_lag: int = DEFAULT_MAX_LAG,
    min_fraction_inside: float = MIN_FRACTION_INSIDE,
) -> dict[str, Any]:
    """The five correlation tests of Billings & Voon on residuals `e` of a model driven by input `u`.

    Args:
        u: the input, aligned with `e` (same length, sample by sample).
        e: the residuals `y - yhat`.
        max_lag: the largest lag tested.
        min_fraction_inside: the threshold of the fraction rule (`passed_fraction_rule`).

    Returns:
        `{"tests": {key: result}, "n_samples": N, "max_lag": max_lag, "band": 1.96 / sqrt(N),
        "passed": every test passed}`; keys as in `TESTS`. Each result holds:

        - `lags`, `values` (arrays) and `band`;
        - `inside`: every value inside the band (`phi_ee` at lag 0 excepted, as in all that follows);
        - `fraction_inside`, `n_outside`: how many of the m values are inside / outside the band;
        - `max_abs`: the largest |value|;
        - `count_limit`, `spike_limit`: how many values white residuals may have outside the band, and
          how large the largest may be, by chance: `chance_limit(m)` and `spike_band(m, N)` for the
          tests on the residuals alone (`phi_ee`, `phi_e_eu`: their second signal is white too under the
          null), `correlated_limits` for the tests with the input (`phi_ue`, `phi_u2e`, `phi_u2e2`);
        - `passed`: `n_outside <= count_limit` and `max_abs <= spike_limit`;
        - `passed_fraction_rule`: `fraction_inside >= min_fraction_inside`.

    Why `passed` is not the fraction rule: with a 95 % band, one value in twenty of white residuals lies
    outside on average, so "at least 95 % inside" fails a valid model about one test in three; and it
    passes a model that misses one term, whose residuals show a single large value (one value in 41
    outside is 97.6 % inside). `passed` therefore allows as many values outside as chance makes likely
    (at `CHANCE_LEVEL`) and no value beyond what chance reaches (at `SPIKE_LEVEL`).

    Why the input tests have limits of their own: a value outside the band is a 5 % event at each lag,
    but for a slow input the values at neighbouring lags are nearly the same number, so white
    residuals put many of them outside at once. Binomial limits, which take the values as
    independent, then fail valid models: on the test parts of the project's identification records
    (held input levels), white residuals passed each input test 84-94 % of the time and all five
    69-74 % (89 % on a white input). With these limits and levels: all five 97-98 % there and 97 % on
    a white input (300 draws each). On a short record with a slow input, the input tests have little
    power: their limits approach a single value at the spike limit.
    """
    u = np.asarray(u, dtype=np.float64).ravel()
    e = np.asarray(e, dtype=np.float64).ravel()
    if u.size != e.size:
        raise ValueError(f"u and e must have the same length (got {u.size} and {e.size})")
    if isinstance(max_lag, bool) or int(max_lag) != max_lag or max_lag < 1:
        raise ValueError(f"max_lag must be an integer >= 1 (got {max_lag!r})")
    n = e.size
    if n <= 2 * max_lag:
        raise ValueError(f"{n} samples are too few for max_lag = {max_lag}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(e))):
        raise ValueError("u and e must be finite")

    uc, ec = _centred(u), _centred(e)
    u2 = _centred(uc**2)
    e2 = _centred(ec**2)
    eu = _centred(ec * uc)
    pos = np.arange(0, max_lag + 1)
    both = np.arange(-max_lag, max_lag + 1)
    band = BAND_Z / math.sqrt(n)

    raw = {
        "phi_ee": (pos, _xcorr(ec, ec, pos)),
        "phi_ue": (both, _xcorr(ec, uc, both)),
        "phi_e_eu": (pos, _xcorr(ec, eu, pos + 1)),
        "phi_u2e": (both, _xcorr(ec, u2, both)),
        "phi_u2e2": (both, _xcorr(e2, u2, both)),
    }
    # the input tests' limits, one per signal: phi_u2e and phi_u2e2 share (u^2)' and their lags
    input_limits = {"u": correlated_limits(uc, both, n), "u2": correlated_limits(u2, both, n)}
    input_signal = {"phi_ue": "u", "phi_u2e": "u2", "phi_u2e2": "u2"}
    tests: dict[str, dict[str, Any]] = {}
    for key, (lags, values) in raw.items():
        judged = np.abs(values[lags != 0] if key == "phi_ee" else values)
        m = int(judged.size)
        if key in input_signal:
            count_limit, spike_limit = input_limits[input_signal[key]]
        else:
            count_limit, spike_limit = chance_limit(m), spike_band(m, n)
        n_outside = int(np.sum(judged > band))
        fraction = 1.0 - n_outside / m
        max_abs = float(judged.max())
        tests[key] = {
            "lags": lags,
            "values": values,
            "band": band,
            "inside": n_outside == 0,
            "fraction_inside": fraction,
            "n_outside": n_outside,
            "max_abs": max_abs,
            "count_limit": count_limit,
            "spike_limit": spike_limit,
            "passed": n_outside <= count_limit and max_abs <= spike_limit,
            "passed_fraction_rule": fraction >= min_fraction_inside,
        }
    passed = all(t["passed"] for t in tests.values())
    log.debug("correlation tests on %d samples: %s", n, {k: t["n_outside"] for k, t in tests.items()})
    return {"tests": tests, "n_samples": n, "max_lag": int(max_lag), "band": band, "passed": passed}


def correlation_figure(report: dict[str, Any]) -> Figure:
    """One panel per correlation test: the values as stems, the 95 % band as dashed lines, the spike limit as
    dotted ones, pass/fail in the title.

    `report` is a `validation_report` result or a `correlation_tests` result. The figure is built
    without pyplot (no backend needed); save it with `fig.savefig(path)`.
    """
    corr = report.get("correlation", report)
    tests = corr["tests"]
    fig = Figure(figsize=(_FIGURE_WIDTH_IN, _PANEL_HEIGHT_IN * len(tests)))
    axes = fig.subplots(len(tests), 1, squeeze=False)[:, 0]
    for ax, (key, result) in zip(axes, tests.items(), strict=True):
        lags, values, band = np.asarray(result["lags"]), np.asarray(result["values"]), float(result["band"])
        ax.stem(lags, values, basefmt=" ")
        ax.axhline(band, linestyle="--", color="tab:red", linewidth=1)
        ax.axhline(-band, linestyle="--", color="tab:red", linewidth=1)
        if "spike_limit" in result:  # the largest |value| chance reaches (`correlation_tests`)
            for sign in (1.0, -1.0):
                ax.axhline(sign * float(result["spike_limit"]), linestyle=":", color="tab:gray", linewidth=1)
        ax.axhline(0.0, color="black", linewidth=0.5)
        verdict = "passed" if result["passed"] else "failed"
        ax.set_title(f"{TESTS.get(key, key)}: {verdict} ({100 * result['fraction_inside']:.0f} % inside)")
        ax.set_xlabel(r"$\tau$")
        ax.set_xlim(lags.min() - 1, lags.max() + 1)
    return fix_layout(fig, Margins(row_gap=0.85))
