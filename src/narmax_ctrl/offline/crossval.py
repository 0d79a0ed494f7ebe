"""Selection of the polynomial model by blocked cross-validation of its free run (30) on the training record.

The rows given to the selection (the training and validation parts; the test part is never seen) are cut
into `poly.cv_folds` contiguous blocks, `poly.cv_repeats` times with the cuts moved on (a short record's
score depends on where the cuts fall: a block with one step of the input against a block with none). For
each block, forward selection (FROLS, `structure.frols`) runs
on the other rows (less the `max_lag` rows after the block, whose regressors reach into it) and every
candidate is simulated on the held-out block from its measured first outputs. A candidate is a degree
(1 .. `poly.degree`: the candidates of a lower degree are a subset), a number of terms (a prefix of that
fold's selection order) and a noise order (a prefix of `poly.noise_lags`, none included: the noise terms
change the process coefficients through extended least squares, not the free run itself). Its score is
the mean over the folds of the held-out free-run RMSE over the standard deviation of all the selection
rows' output (a block's own spread would let a block near a steady state, whose spread is small, outweigh
the others); a diverging run saturates: a huge score.

The rule (one standard error): of the candidates whose mean is within `poly.cv_se` standard errors (of the
best candidate's mean over the folds) of the best mean, the simplest: lowest degree, then fewest terms,
then the shortest noise order. A difference within the folds' spread does not justify a larger model.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
from collections.abc import Sequence

import numpy as np

from .. import data
from ..config import PolyCfg
from ..models.polynomial import PolyNarx
from . import stability
from .estimation import els
from .structure import Search, finish

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Candidate:
    """One model class the cross-validation scores."""

    degree: int
    n_terms: int
    noise_lags: tuple[int, ...]

    def complexity(self) -> tuple[int, int, int]:
        return self.degree, self.n_terms, len(self.noise_lags)

    def as_dict(self) -> dict:
        return {"degree": self.degree, "n_terms": self.n_terms, "noise_lags": list(self.noise_lags)}


def fold_rows(k: np.ndarray, folds: int, m: int, repeats: int = 1) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per fold, the positions in `k` (the rows' sample numbers) it trains on and those it holds out: `folds`
    contiguous blocks of the rows, each held out once; with `repeats`, again with the cuts moved on by
    `1 / repeats` of a block each time (the last block wrapping round to the first rows). The rows whose
    regressors (lags up to `m`) reach into the held-out block are left out of its training rows."""
    n = len(k)
    if n < folds * (m + 2):
        raise ValueError(f"poly.cv_folds: {n} rows are too few for {folds} folds of the model's lags ({m})")
    out = []
    for r in range(repeats):
        shift = round(r * n / folds / repeats)
        edges = np.linspace(0, n, folds + 1).round().astype(int) + shift
        for a, b in itertools.pairwise(edges):
            held = np.arange(a, b) % n
            reach = np.zeros(n, dtype=bool)
            for j in range(m + 1):
                reach |= np.isin(k - j, k[held])
            out.append((np.flatnonzero(~reach), np.sort(held)))
    return out


def noise_orders(noise_lags: Sequence[int]) -> list[tuple[int, ...]]:
    """The noise orders tried: none and every prefix of `noise_lags`."""
    lags = tuple(noise_lags)
    return [lags[:i] for i in range(len(lags) + 1)]


def fold_scores(X: np.ndarray, Y: np.ndarray, k: np.ndarray, u: np.ndarray, y: np.ndarray, lags: data.Lags,
                cfg: PolyCfg, S_u: float, S_y: float) -> tuple[list[Candidate], np.ndarray]:  # fmt: skip
    """The candidates and their held-out free-run NRMSE, `(folds, candidates)` (inf where a fold's selection
    stopped short of a size). `X`, `Y` (output units), `k`: the selection rows."""
    Ys = S_y * np.asarray(Y, dtype=float)
    cands: list[Candidate] = [Candidate(d, n, nl) for d in range(1, cfg.degree + 1)
                              for nl in noise_orders(cfg.noise_lags) for n in range(1, cfg.max_terms + 1)]  # fmt: skip
    pos = {c: i for i, c in enumerate(cands)}
    folds = fold_rows(k, cfg.cv_folds, lags.max_lag, cfg.cv_repeats)
    spread = float(np.std(y[k]))
    scores = np.full((len(folds), len(cands)), np.inf)
    for f, (train, held) in enumerate(folds):
        for d in range(1, cfg.degree + 1):
            cd = dataclasses.replace(cfg, degree=d)
            sr = Search(X[train], Ys[train], k, {"train": train, "val": held}, u, y, lags, cd, S_u, S_y)
            order = sr.forward(sr.constrained)[0]
            if not order:
                continue
            for nl in noise_orders(cfg.noise_lags):
                th = np.vstack([sr.full(order[:n], fit(sr, order[:n], nl)[0]) for n in range(1, len(order) + 1)])
                # RMSE over the selection rows' spread: a block near a steady state (small spread of its own)
                # does not outweigh the others
                val = sr.validation_nrmse(th) * float(np.std(y[k[held]])) / spread
                for n, v in enumerate(val, 1):
                    scores[f, pos[Candidate(d, n, nl)]] = v if math.isfinite(v) else np.inf
    return cands, scores


def ranking(cands: list[Candidate], scores: np.ndarray, se: float, blocks: int) -> tuple[list[int], dict]:
    """The candidates in the order to try (the one-standard-error choice first, then the others within the
    rule by simplicity, then the rest by mean score; those that diverge on a fold left out), and a report.
    The standard error of the best candidate's mean counts `blocks` independent folds (the repeats' overlap)."""
    mean = scores.mean(0)
    finite = np.isfinite(mean)
    if not finite.any():
        raise ValueError("poly.selection=cv: every candidate's free run diverges on some fold")
    best = int(np.argmin(np.where(finite, mean, np.inf)))
    sd = float(scores[:, best].std(ddof=1)) / math.sqrt(blocks) if len(scores) > 1 else 0.0
    limit = float(mean[best]) + se * sd
    within = sorted(np.flatnonzero(finite & (mean <= limit)), key=lambda i: cands[i].complexity())
    rest = sorted(np.flatnonzero(finite & (mean > limit)), key=lambda i: mean[i])
    order = [int(i) for i in [*within, *rest]]
    c = order[0]
    report = {"folds": len(scores), "best": cands[best].as_dict() | {"mean": float(mean[best]), "se": sd},
              "limit": limit, "chosen": cands[c].as_dict() | {"mean": float(mean[c])},
              "chosen_fold_nrmse": scores[:, c].tolist(),
              "diverging_candidates": int((~finite).sum())}  # fmt: skip
    return order, report


def by_size(cands: list[Candidate], scores: np.ndarray, chosen: Candidate) -> list[float | None]:
    """The mean fold score of each size of the chosen degree and noise order (null where a fold diverged)."""
    mean = scores.mean(0)
    same = [i for i, c in enumerate(cands) if (c.degree, c.noise_lags) == (chosen.degree, chosen.noise_lags)]
    out = [float(mean[i]) for i in same]
    return [v if math.isfinite(v) else None for v in out]


def fit(sr: Search, cols: Sequence[int], noise_lags: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """The process and noise coefficients of the terms `cols` on the training rows of `sr`: least squares,
    or extended least squares with the noise terms `noise_lags` (and `poly.noise_u_lags`)."""
    F = sr.F if noise_lags and sr.cfg.noise_u_lags else None
    theta, c, _ = els(sr.P[:, list(cols)], sr.Y, sr.k_train, list(noise_lags), sr.cfg.els_iterations, F)
    return theta, c


def select(X: np.ndarray, Y: np.ndarray, k: np.ndarray, parts: dict[str, slice], u: np.ndarray, y: np.ndarray,
           lags: data.Lags, cfg: PolyCfg, S_u: float, S_y: float) -> tuple[PolyNarx, dict, list[int]]:  # fmt: skip
    """`structure.select` by cross-validation: the candidate chosen on the training and validation rows
    (`fold_scores`, `ranking`), refitted on all of them; the first in the ranking whose free run passes the
    stability check (`stability`). The model, its report and the columns of `X` it keeps."""
    if cfg.output_error:
        raise ValueError("poly.output_error: the output-error step runs with poly.selection=validation only")
    rows = np.arange(parts["val"].stop)  # the training and validation parts: the test part is not seen
    Ys = S_y * np.asarray(Y, dtype=float)
    cands, scores = fold_scores(X[rows], Y[rows], k[rows], u, y, lags, cfg, S_u, S_y)
    ranked, cv = ranking(cands, scores, cfg.cv_se, cfg.cv_folds)
    log.info("polynomial model: cross-validation (%d folds) of %d candidates: best mean free-run NRMSE %.4g "
             "(degree %d, %d terms, noise lags %s); the simplest within %g standard errors: %.4g (degree %d, %d "
             "terms, noise lags %s)", cv["folds"], len(cands), cv["best"]["mean"], cv["best"]["degree"],
             cv["best"]["n_terms"], cv["best"]["noise_lags"], cfg.cv_se, cv["chosen"]["mean"],
             cv["chosen"]["degree"], cv["chosen"]["n_terms"], cv["chosen"]["noise_lags"])  # fmt: skip
    searches: dict[tuple, tuple] = {}  # by (degree, noise lags): the search on all rows and its order
    checker = None
    for i in ranked:
        cand = cands[i]
        cd = dataclasses.replace(cfg, degree=cand.degree, noise_lags=list(cand.noise_lags),
                                 noise_u_lags=list(cfg.noise_u_lags) if cand.noise_lags else [])  # fmt: skip
        key = (cand.degree, cand.noise_lags)
        if key not in searches:
            sr = Search(X[rows], Ys[rows], k, {"train": rows, "val": rows}, u, y, lags, cd, S_u, S_y)
            searches[key] = sr, *sr.forward(sr.constrained)
        sr, order, errs = searches[key]
        checker = checker or stability.Checker.of(sr, k[rows], cfg.stability)
        if len(order) < cand.n_terms:
            continue
        theta, c = fit(sr, order[: cand.n_terms], cand.noise_lags)
        hit = checker.first_exit(sr, order[: cand.n_terms], theta)
        if hit is not None:
            checker.reject(cand.as_dict() | {"cv_mean": float(scores[:, i].mean())}, hit)
            continue
        if i != ranked[0]:
            cv["chosen"] = cand.as_dict() | {"mean": float(scores[:, i].mean())}
            cv["chosen_fold_nrmse"] = scores[:, i].tolist()
        extra = {"cv": cv, "val_free_run_nrmse_by_size": by_size(cands, scores, cand), "stability": checker.report()}
        return finish(sr, order, errs, cand.n_terms, theta, c, extra)
    raise ValueError(
        f"poly.stability: no candidate simulates the record within the bound "
        f"{checker.describe() if checker else ''}; lower poly.max_terms or poly.degree"
    )
