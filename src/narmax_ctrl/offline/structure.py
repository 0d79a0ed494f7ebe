"""Structure selection of the polynomial NARMAX model: which lags and products, chosen by the data.

1. Candidates: every product of at most `degree` of the regressors `u_{k-i}` (`i = 0..max_u_lag`) and
   `y_{k-j}` (`j = 1..max_y_lag`), the constant included.
2. Forward orthogonal least squares (FROLS, Billings' error-reduction ratio): at each step the candidate
   whose part orthogonal to the terms already chosen explains the most of `y` on the training rows,
   among those that keep the model invertible (`max_zero`, below).
3. The model size: of the first `max_terms` terms in that order, the shortest prefix whose least-squares
   model's **free run** on the validation part is within `parsimony` of the best prefix (all prefixes
   are simulated at once).
4. The coefficients of the chosen terms by least squares on the training part (re-estimating them on
   the validation part too was measured: no better on the simulated records, worse on the measured
   one); with noise terms (`noise_lags`) by extended least squares: process and moving-average
   coefficients re-estimated together on the previous pass's one-step residuals, `els_iterations`
   passes. The noise model is kept only when the de-biased process part simulates the validation
   part at least as well as plain least squares.

Output error (`output_error`, for sensor noise): process coefficients by the training part's free-run
error (`estimation.output_error`), the noise model dropped. Output noise biases the equation-error
estimates that steps 2-3 rest on, and with them the invertibility test, which then turns away terms
the noise-free model keeps. So the candidates refined are the chosen model and every
`output_error_step`-th prefix of the order selected without the bound; a refinement that leaves the
bound goes back along its way to the last point within it (`BISECTIONS`). Where the best refinement
lies beyond the bound, its free run, a record as the plant would give it without the noise, is
selected on again within the bound (`denoised`), and that model refined too. Of the refined models
within the bound, and no worse than the chosen one by more than `parsimony`, those whose free-run
residuals on the validation part pass the correlation tests (`correlation.correlation_tests`) come
first, then the best validation free run (mostly noise there, so no margin).

With noise terms, step 2 is repeated `noise_passes` times on the data with the noise part taken out:
the residuals of extended least squares on the terms chosen so far give the noise columns, and the
candidates and `y` are projected orthogonally to them before the next forward selection. On a noisy
record the first pass chooses terms that fit the noise's colour (past outputs stand in for past noise);
the later passes choose on what the noise does not explain (measured on the nominal plant with 0.02 V
of measurement noise: docs/identification.md, "Selection with the noise part out").

The chosen model keeps only the lags its terms use. The report gives the largest zero of its input
polynomial over the training rows (`input_zero_max`; null where `d yhat / d u_k = 0` at some row).

Invertibility (`max_zero`): the inverse-model controller solves the model for `u_k`, so the zeros of the
model's input polynomial `b(z) = sum_i (d yhat_k / d u_{k-i}) z^-i` become its poles. A term is admitted
only if the least-squares model with it has every zero of `b` within `max_zero` at every training row.
Without this the full plant's best free run comes from a pole-zero pair near 1 (`u(k)` and `u(k-1)`
nearly cancelling, a zero at 0.99): a slightly better fit whose inverse is nearly unstable.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Sequence
from itertools import combinations_with_replacement
from typing import NamedTuple

import numpy as np
import torch

from .. import correlation, data
from ..config import PolyCfg
from ..models.polynomial import PolyNarx, features, free_run_poly, term_index
from . import stability
from .estimation import els, noise_columns, output_error
from .evaluation import segments
from .zeros import gradient_map, input_polynomial, zero_radius, zeros_within

log = logging.getLogger(__name__)

#: halvings of the way back from an output-error estimate beyond `max_zero` (to 2^-12 of it)
BISECTIONS = 12


def candidates(n_in: int, degree: int) -> list[tuple[int, ...]]:
    """Every product of at most `degree` of `n_in` columns, the constant `()` first."""
    return [t for d in range(degree + 1) for t in combinations_with_replacement(range(n_in), d)]


def n_candidates(n_in: int, degree: int) -> int:
    """`len(candidates(n_in, degree))` without building them: products with repetition, `C(n + d - 1, d)`."""
    return sum(math.comb(n_in + d - 1, d) for d in range(degree + 1))


def frols(P: np.ndarray, y: np.ndarray, n_terms: int,
          admissible: Callable[[list[int]], bool] | None = None) -> tuple[list[int], list[float]]:  # fmt: skip
    """Forward orthogonal least squares: the first `n_terms` columns of `P` in the order of their
    error-reduction ratio `g^2 (w.w) / (y.y)` (`w` the part orthogonal to those chosen); and the ratios.
    With `admissible`, each step takes the best column for which `admissible(chosen + [column])` holds."""
    W = np.array(P, dtype=float)
    yy = float(y @ y)
    chosen: list[int] = []
    errs: list[float] = []
    scale = (W * W).sum(0)
    for _ in range(min(n_terms, P.shape[1])):
        norms = (W * W).sum(0)
        ok = norms > 1e-10 * np.maximum(scale, 1e-300)
        ok[chosen] = False
        if not ok.any():
            break
        err = np.where(ok, (W.T @ y) ** 2 / np.where(ok, norms, 1.0) / yy, -np.inf)
        ranked = (int(i) for i in np.argsort(-err, kind="stable") if ok[i])
        j = next((i for i in ranked if admissible is None or admissible([*chosen, i])), -1)
        if j < 0:
            break
        chosen.append(j)
        errs.append(float(err[j]))
        q = W[:, j] / np.sqrt(norms[j])
        W -= np.outer(q, q @ W)
    return chosen, errs


@dataclasses.dataclass
class Search:
    """What steps 2-4 share: the candidate features of the training rows and the records they come from."""

    X: np.ndarray  # the candidate regressors of the training rows
    Y: np.ndarray  # the training targets in model units (S_y y_k)
    k: np.ndarray  # every row's sample number
    parts: dict[str, slice]
    u: np.ndarray
    y: np.ndarray
    lags: data.Lags
    cfg: PolyCfg
    S_u: float
    S_y: float

    def __post_init__(self) -> None:
        self.cands = candidates(self.X.shape[1], self.cfg.degree)
        self.index = term_index(self.cands, self.X.shape[1])
        self.P = features(self.X, self.index)  # the candidates' values at the training rows
        self.F = self.X[:, list(self.cfg.noise_u_lags)]  # the candidate u columns are lags 0..max_u_lag, in order
        self.n_u = len(self.lags.u)  # the candidate lags are u_{k-0..max_u_lag}, in order
        self.constrained = self.cfg.max_zero is not None and self.n_u > 1
        self.grads = gradient_map(self.cands, self.n_u)
        self.G, self.Py = (self.P.T @ self.P, self.P.T @ self.Y) if self.constrained else (None, None)
        self.k_train, self.k_val = self.k[self.parts["train"]], self.k[self.parts["val"]]

    def full(self, order: Sequence[int], theta: np.ndarray) -> np.ndarray:
        """`theta` of the terms `order` as one row of coefficients over all candidates."""
        th = np.zeros((1, len(self.cands)))
        th[0, list(order)] = theta
        return th

    def invertible(self, cols: list[int], theta: np.ndarray | None = None) -> bool:
        """`max_zero` holds for the model on `cols` (least squares unless `theta`) at every training row."""
        if not self.constrained:
            return True
        if theta is None:  # the normal equations: a test of the zeros, not the final estimate
            theta = np.linalg.lstsq(self.G[np.ix_(cols, cols)], self.Py[cols], rcond=None)[0]
        B = input_polynomial(self.P, self.grads, cols, theta, self.n_u)
        return bool(zeros_within(B, self.cfg.max_zero).all())

    def forward(self, constrained: bool) -> tuple[list[int], list[float]]:
        """Step 2 (within `max_zero` if `constrained`), with the `noise_passes` repeats: the candidates in
        their order of selection and their error-reduction ratios."""
        cfg, P, Y = self.cfg, self.P, self.Y
        admit = self.invertible if constrained else None
        F = self.F
        order, errs = frols(P, Y, cfg.max_terms, admit)
        for _ in range(cfg.noise_passes if cfg.noise_lags and order else 0):  # select again, the noise part out
            e = els(P[:, order], Y, self.k_train, cfg.noise_lags, cfg.els_iterations, F)[2]
            Q = np.linalg.qr(noise_columns(e, self.k_train, cfg.noise_lags, F))[0]
            order, errs = frols(P - Q @ (Q.T @ P), Y - Q @ (Q.T @ Y), cfg.max_terms, admit)
        return order, errs

    def prefixes(self, order: list[int]) -> np.ndarray:
        """Least-squares coefficients (over all candidates) of each prefix of `order`, one row per size."""
        th = np.zeros((len(order), len(self.cands)))
        for n in range(1, len(order) + 1):
            th[n - 1, order[:n]] = np.linalg.lstsq(self.P[:, order[:n]], self.Y, rcond=None)[0]
        return th

    def validation_nrmse(self, th: np.ndarray) -> np.ndarray:
        """The validation free-run NRMSE of each row of `th` (coefficients over all candidates)."""
        return self._validation(th)[0]

    def validation_tests(self, th: np.ndarray) -> tuple[float, bool]:
        """The validation free-run NRMSE of the single model `th`, and whether its free-run residuals pass
        the correlation tests (`correlation.correlation_tests`)."""
        v, us, es = self._validation(th)
        e = np.concatenate(es)
        if not (np.isfinite(e).all() and e.size > 2 * correlation.DEFAULT_MAX_LAG):
            return float(v[0]), False
        return float(v[0]), bool(correlation.correlation_tests(np.concatenate(us), e)["passed"])

    def _validation(self, th: np.ndarray) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
        u, y, lags, m = self.u, self.y, self.lags, self.lags.max_lag
        sq, count, us, es = np.zeros(len(th)), 0, [], []
        for a, b in segments(self.k_val, m):
            with np.errstate(all="ignore"):
                yh = free_run_poly(th, self.index, u[a:b], y[a : a + m], lags.u, lags.y, self.S_u, self.S_y)
            sq += np.nan_to_num(((yh - y[a + m : b]) ** 2).sum(-1), nan=np.inf)
            count += b - a - m
            us.append(u[a + m : b])
            es.append(y[a + m : b] - yh[0])
        return np.sqrt(sq / max(count, 1)) / float(np.std(y[self.k_val])), us, es


class Refined(NamedTuple):
    """A model the output-error step considered: the terms `order[:size]` (candidate numbers, error-reduction
    ratios `errs`) with coefficients `theta`, its validation free run, whether it is within `max_zero`, and
    whether its validation residuals pass the correlation tests."""

    order: list[int]
    errs: list[float]
    size: int
    theta: np.ndarray
    val: float
    within: bool
    white: bool


class Choice(NamedTuple):
    """`choose_size`'s model: the terms `order[:n]`, process and noise coefficients, the output-error step's
    validation free run (None: not kept) and report, and the validation figures (with `n_terms_ls`)."""

    order: list[int]
    errs: list[float]
    n: int
    theta: np.ndarray
    noise: np.ndarray
    val_oe: float | None
    oe_sizes: dict
    vals: dict


def output_error_search(sr: Search, order: list[int], errs: list[float], n: int, theta: np.ndarray,
                        chosen_val: float) -> tuple[Refined | None, dict[str, Refined]]:  # fmt: skip
    """The output-error step of `select` (module docstring) from the chosen model (`order[:n]`, `theta`,
    validation free run `chosen_val`): the pick, or None, and every model refined, by name."""
    cfg = sr.cfg
    # Under output noise the equation-error estimates that steer the selection are biased (the noise
    # in the lagged outputs), so the invertibility test on them rejects terms the noise-free model
    # keeps: the unconstrained order's prefixes are refined too, and the bound tested on the result.
    free = sr.forward(False) if sr.constrained else (order, errs)
    th_free = sr.prefixes(free[0])
    refined: dict[str, Refined] = {}
    unbounded: list[Refined] = []  # as refined, before any bound

    def refine(name: str, o: list[int], er: list[float], size: int, th0: np.ndarray) -> None:
        """Output error from `th0`; beyond the bound, back along the way to the last point within it."""
        th_oe = output_error(th0, sr.index[o[:size]], sr.u, sr.y, sr.k_train, sr.lags, sr.S_u, sr.S_y,
                             cfg.output_error_evaluations)  # fmt: skip
        v, white = sr.validation_tests(sr.full(o[:size], th_oe))
        within = sr.invertible(o[:size], th_oe)
        unbounded.append(Refined(o, er, size, th_oe, v, within, white))
        if not within and sr.invertible(o[:size], th0):
            lo, hi = 0.0, 1.0  # th0 + t (th_oe - th0) is within the bound at t = lo, beyond it at hi
            for _ in range(BISECTIONS):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if sr.invertible(o[:size], th0 + mid * (th_oe - th0)) else (lo, mid)
            consider(name, o, er, size, th0 + lo * (th_oe - th0))
        else:
            refined[name] = unbounded[-1]

    def consider(name: str, o: list[int], er: list[float], size: int, th: np.ndarray) -> None:
        v, white = sr.validation_tests(sr.full(o[:size], th))
        refined[name] = Refined(o, er, size, th, v, sr.invertible(o[:size], th), white)

    refine(f"chosen {n}", order, errs, n, theta)
    for size in range(cfg.output_error_step, len(free[0]) + 1, cfg.output_error_step):
        if sr.constrained or size != n:
            refine(f"unconstrained {size}", *free, size, th_free[size - 1, free[0][:size]])
    surrogate = min(unbounded, key=lambda r: r.val)
    if not surrogate.within:
        # beyond the bound: its free run is the record with the noise out, on which to select within it
        o, er, th0 = denoised(surrogate, sr)
        if o:
            consider(f"denoised {len(o)}", o, er, len(o), th0)
            refine(f"denoised {len(o)}, refined", o, er, len(o), th0)
    # first those whose validation residuals pass the correlation tests, then the best validation free
    # run (under output noise that is mostly the noise: a margin would hide model errors of its size)
    picked = min((r for r in refined.values() if r.within and r.val <= chosen_val * (1 + cfg.parsimony)),
                 key=lambda r: (not r.white, r.val), default=None)  # fmt: skip
    return picked, refined


def denoised(surrogate: Refined, sr: Search) -> tuple[list[int], list[float], np.ndarray]:
    """The terms (candidate numbers, in order), error-reduction ratios and least-squares coefficients that
    the selection within `max_zero` chooses on the free run of `surrogate` (an output-error model beyond
    the bound, as in `output_error_search`): a record as the plant would give it without the output noise,
    on which the noise does not mislead the invertibility test. Empty where no term is admissible."""
    order, size, theta = surrogate.order, surrogate.size, surrogate.theta
    u, y, k, lags, m = sr.u, sr.y, sr.k, sr.lags, sr.lags.max_lag
    y_sim = np.array(y, dtype=float)  # each contiguous run from its measured first outputs
    for a, b in segments(k, m):
        with np.errstate(all="ignore"):
            y_sim[a + m : b] = free_run_poly(sr.full(order[:size], theta), sr.index, u[a:b], y[a : a + m], lags.u,
                                             lags.y, sr.S_u, sr.S_y)[0]  # fmt: skip
    X_sim = data.regressors(u, y_sim, lags, sr.S_u, sr.S_y)[0][k - m]  # the rows of `k`
    plain = dataclasses.replace(sr.cfg, output_error=False, noise_lags=[], noise_u_lags=[], noise_passes=0)
    try:
        model, report, used = select(X_sim, y_sim[k], k, sr.parts, u, y_sim, lags, plain, sr.S_u, sr.S_y)
    except ValueError:
        return [], [], np.zeros(0)
    pos = {t: j for j, t in enumerate(sr.cands)}
    order = [pos[tuple(sorted(used[i] for i in t))] for t in model.terms]
    return order, list(report["err"]), model.theta.detach().numpy().astype(float)


def select(X: np.ndarray, Y: np.ndarray, k: np.ndarray, parts: dict[str, slice], u: np.ndarray, y: np.ndarray,
           lags: data.Lags, cfg: PolyCfg, S_u: float, S_y: float) -> tuple[PolyNarx, dict, list[int]]:  # fmt: skip
    """Steps 1-4 on the candidate regressors `X` of every lag in `lags` (rows `k` of the samples `u`,
    `y`; targets `Y` in output units; the `train` part fits, the `val` part chooses the size). The
    model, a report (terms in words, error-reduction ratios, validation free-run NRMSE per size) and
    the columns of `X` it keeps. A size whose model fails the stability check (`stability`, on the
    training and validation rows) is not chosen."""
    tr = parts["train"]
    Y = S_y * np.asarray(Y, dtype=float)  # the model predicts S_y y_k
    sr = Search(X[tr], Y[tr], k, parts, u, y, lags, cfg, S_u, S_y)
    order, errs = sr.forward(sr.constrained)
    if not order:
        raise ValueError(f"poly.max_zero: no term keeps the model's input zeros within {cfg.max_zero}")
    thetas = sr.prefixes(order)
    val = sr.validation_nrmse(thetas)
    checker = stability.Checker.of(sr, k[: parts["val"].stop], cfg.stability)
    while True:
        if not np.isfinite(val).any():
            raise ValueError("poly.stability: no size of the selected model simulates the record within the bound "
                             f"{checker.describe()}; lower poly.max_terms or poly.degree")  # fmt: skip
        picked = choose_size(sr, order, errs, thetas, val)
        hit = checker.first_exit(sr, picked.order[: picked.n], picked.theta)
        if hit is None:
            break
        checker.reject({"n_terms": picked.n, "noise": bool(picked.noise.size), "output_error": picked.val_oe
                        is not None}, hit)  # fmt: skip
        val[picked.vals["n_terms_ls"] - 1] = np.inf  # the size of `order` it came from: not to be chosen again
    order, errs, n, theta, c, val_oe, oe_sizes, vals = picked
    vals.pop("n_terms_ls")
    return finish(sr, order, errs, n, theta, c, vals | {"output_error": val_oe is not None,
                  "val_free_run_nrmse_output_error": val_oe, "val_free_run_nrmse_output_error_by_size": oe_sizes,
                  "stability": checker.report()})  # fmt: skip


def choose_size(sr: Search, order: list[int], errs: list[float], thetas: np.ndarray, val: np.ndarray) -> Choice:
    """Steps 3-4 (and the output-error step) by the validation part's free run `val` of each prefix
    (`inf`: a size not to choose); the validation figures hold the size of `order` chosen before the
    output-error step (`n_terms_ls`)."""
    cfg = sr.cfg
    best = float(np.min(val))
    n = int(np.flatnonzero(val <= best * (1 + cfg.parsimony))[0]) + 1
    # the noise model stays only if its (de-biased) process part also simulates the validation part better
    theta, c, _ = els(sr.P[:, order[:n]], sr.Y, sr.k_train, cfg.noise_lags, cfg.els_iterations, sr.F)
    val_els = float(val[n - 1])
    if cfg.noise_lags:
        val_els = float(sr.validation_nrmse(sr.full(order[:n], theta))[0])
        if not (val_els <= val[n - 1] and sr.invertible(order[:n], theta)):
            theta, c = thetas[n - 1, order[:n]], np.zeros(0)
    chosen_val = val_els if c.size else float(val[n - 1])
    val_oe, oe_sizes, n_ls = None, {}, n
    by_size = val
    if cfg.output_error:
        picked, refined = output_error_search(sr, order, errs, n, theta, chosen_val)
        oe_sizes = {name: {"val_free_run_nrmse": r.val, "within_max_zero": r.within, "validation_tests_passed": r.white}
                    for name, r in refined.items()}  # fmt: skip
        if picked is None:
            log.info("polynomial model: output error not kept (no refined model within poly.max_zero simulates "
                     "the validation part within parsimony of %.4g)", chosen_val)  # fmt: skip
        else:
            by_size = sr.validation_nrmse(sr.prefixes(picked.order)) if picked.order is not order else val
            order, errs, n, theta, val_oe = picked.order, picked.errs, picked.size, picked.theta, picked.val
            c = np.zeros(0)
    vals = {"val_free_run_nrmse_by_size": [float(v) if np.isfinite(v) else None for v in by_size],
            "val_free_run_nrmse_ls": float(by_size[n - 1]), "val_free_run_nrmse_els": val_els,
            "n_terms_ls": n_ls}  # fmt: skip
    return Choice(order, errs, n, theta, c, val_oe, oe_sizes, vals)


def finish(sr: Search, order: list[int], errs: list[float], n: int, theta: np.ndarray, c: np.ndarray,
           extra: dict) -> tuple[PolyNarx, dict, list[int]]:  # fmt: skip
    """The model of the terms `order[:n]` with process coefficients `theta` and noise coefficients `c` (the
    lags of `sr.cfg`; none if `c` is empty), a report (`extra` added) and the columns of the candidate
    regressors it keeps."""
    cfg, cands, n_u, lags = sr.cfg, sr.cands, sr.n_u, sr.lags
    terms = [cands[j] for j in order[:n]]
    noise_lags, noise_u_lags = (cfg.noise_lags, cfg.noise_u_lags) if c.size else ([], [])
    # keep only the columns (lags) the terms and the noise model use, renumbered
    used = sorted({i for t in terms for i in t} | {0} | set(noise_u_lags))  # u_k stays: the gain b0 is d yhat/d u_k
    if not any(i >= n_u for i in used):
        used.append(n_u)  # at least one output lag
    col = {old: new for new, old in enumerate(used)}
    u_keep = [lags.u[i] for i in used if i < n_u]
    y_keep = [lags.y[i - n_u] for i in used if i >= n_u]
    radius = float(zero_radius(input_polynomial(sr.P, sr.grads, order[:n], theta, n_u)).max())
    if sr.constrained and not radius < cfg.max_zero:  # the selection tested the normal equations' solution
        log.warning("polynomial model: an input zero of %.4g lies beyond poly.max_zero = %g", radius, cfg.max_zero)
    model = PolyNarx(u_keep, y_keep, [[col[i] for i in t] for t in terms], sr.S_u, sr.S_y, noise_lags, noise_u_lags,
                     output_error=bool(extra.get("output_error")))  # fmt: skip
    with torch.no_grad():
        model.theta.copy_(torch.as_tensor(theta))
        model.noise.copy_(torch.as_tensor(c))
    report = {"terms": model.describe(), "err": errs[:n], "n_terms": n, "degree": model.degree, "u_lags": u_keep,
              "y_lags": y_keep, "noise_lags": list(noise_lags), "noise_u_lags": list(noise_u_lags),
              "noise": c.tolist(), "max_zero": cfg.max_zero,
              "input_zero_max": radius if math.isfinite(radius) else None} | extra  # fmt: skip
    by_size = report.get("val_free_run_nrmse_by_size") or []
    score = by_size[n - 1] if len(by_size) >= n and by_size[n - 1] is not None else math.nan
    log.info("polynomial model: %d terms (%s %.4g; largest input zero %.3g): %s", n,
             "cross-validated free-run NRMSE" if "cv" in extra else "validation free-run NRMSE", score, radius,
             " + ".join(model.describe()))  # fmt: skip
    return model, report, used
