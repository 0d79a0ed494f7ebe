"""Range checks of the `offline:` node (`OfflineCfg`) and of a record file's settings, and the offline keys a
stage so configured does not read.

Keys are named relative to the node (`model.poly.degree`); `checks.validate` runs `check_offline` under
`rules.under("offline")`, so its messages say `offline.model.poly.degree`. The offline stage runs
`check_model` and `check_controller` itself on the settings it is given from Python (`offline.stage.check`).
"""

from __future__ import annotations

import math
from pathlib import Path

from .. import arguments as arg
from ..arguments import MAX_THREADS
from ..artifacts import check_creatable
from ..excitation import KINDS as EXCITATION_KINDS
from .rules import ConfigError, is_count, named, owns, refuse, require, shared
from .schema import ControllerCfg, DataCfg, ExcitationCfg, ModelCfg, OfflineCfg, PolyCfg

#: the excitation keys each kind reads, besides kind, n_samples, lo, hi and margin
EXCITATION_KEYS: dict[str, tuple[str, ...]] = {
    "blocks": ("block", "fast_hold_min", "fast_hold_max", "fast_amp", "slow_hold_min", "slow_hold_max", "lp_tau",
               "block_s", "slow_hold_min_s", "slow_hold_max_s", "lp_tau_s"),
    "aprbs": ("hold_min", "hold_max"),
    "white": (),
    "multisine": ("f_min", "f_max", "n_freqs"),
    "chirp": ("f_min", "f_max"),
}  # fmt: skip
#: the `model` keys each plant-model kind (`models.kinds`) alone reads, and why under it the others' are unused
MODEL_KIND_KEYS: dict[str, tuple[tuple[str, ...], str]] = {
    "network": (("u_lags", "y_lags", "hidden", "activation", "val_free_run", "rlo"),
                "the plant model is the network (model.kind)"),
    "polynomial": (("poly",), "the plant model is the polynomial (model.kind): its terms are searched with model.poly"),
}  # fmt: skip
ECHO_MODES = ("off", "plant", "estimate")  # model.echo
POLY_SELECTIONS = ("auto", "validation", "cv")  # model.poly.selection (`offline.crossval`, `offline.structure`)
TRAININGS = ("direct", "specialized")  # controller.training and controller.fallback (`offline.inverse`)


@owns("excitation")
def check_excitation(ex: ExcitationCfg, Ts: float | None) -> None:
    """The excitation keys its kind reads (`Ts`: the period it is sampled at; None: several, checked per period)."""
    if ex.kind not in EXCITATION_KINDS:
        refuse("excitation.kind", f": unknown excitation kind {ex.kind!r}; allowed: {', '.join(EXCITATION_KINDS)}")
    require(ex.n_samples >= 100, "excitation.n_samples", ">= 100", ex.n_samples)
    require(ex.margin >= 0, "excitation.margin", ">= 0 (x input scale)", ex.margin)
    if ex.lo is not None and ex.hi is not None:
        require(ex.lo < ex.hi, "excitation.lo", f"< {named('excitation.hi')} = {ex.hi:g}", ex.lo)
    if ex.kind == "blocks":
        require(ex.block > 0, "excitation.block", "> 0 (x time scale)", ex.block)
        top = f"{named('excitation.fast_hold_max')} = {ex.fast_hold_max}"
        require(1 <= ex.fast_hold_min <= ex.fast_hold_max, "excitation.fast_hold_min", f"in [1, {top}] (samples)",
                ex.fast_hold_min)  # fmt: skip
        require(ex.fast_amp is None or ex.fast_amp > 0, "excitation.fast_amp", "> 0 or null", ex.fast_amp)
        require(ex.slow_hold_min > 0, "excitation.slow_hold_min", "> 0 (x time scale)", ex.slow_hold_min)
        require(ex.slow_hold_min <= ex.slow_hold_max, "excitation.slow_hold_max",
                f">= {named('excitation.slow_hold_min')} = {ex.slow_hold_min:g}", ex.slow_hold_max)  # fmt: skip
        require(ex.lp_tau >= 0, "excitation.lp_tau", ">= 0 (x time scale)", ex.lp_tau)
        for key in ("block_s", "slow_hold_min_s", "slow_hold_max_s"):
            value = getattr(ex, key)
            require(value is None or value > 0, f"excitation.{key}", "> 0 [s] or null", value)
        require(ex.lp_tau_s is None or ex.lp_tau_s >= 0, "excitation.lp_tau_s", ">= 0 [s] or null", ex.lp_tau_s)
        lo_s, hi_s = ex.slow_hold_min_s, ex.slow_hold_max_s
        require(lo_s is None or hi_s is None or lo_s <= hi_s, "excitation.slow_hold_max_s",
                f">= {named('excitation.slow_hold_min_s')} = {lo_s} s", hi_s)  # fmt: skip
    elif ex.kind == "aprbs":
        require(1 <= ex.hold_min <= ex.hold_max, "excitation.hold_min",
                f"in [1, {named('excitation.hold_max')} = {ex.hold_max}] (samples)", ex.hold_min)  # fmt: skip
    elif ex.kind in ("multisine", "chirp"):
        low = ex.f_min > 0 if ex.kind == "multisine" else ex.f_min >= 0
        require(low, "excitation.f_min", "> 0 [Hz]" if ex.kind == "multisine" else ">= 0 [Hz]", ex.f_min)
        require(ex.f_min <= ex.f_max, "excitation.f_max", f">= {named('excitation.f_min')} = {ex.f_min:g} Hz", ex.f_max)
        if Ts is not None:
            require(ex.f_max < 0.5 / Ts, "excitation.f_max", f"below the Nyquist frequency {0.5 / Ts:g} Hz of "
                    f"the period {Ts:g} s", ex.f_max)  # fmt: skip
        if ex.kind == "multisine":  # more frequencies than a record resolves are no excitation (and no memory)
            require(1 <= ex.n_freqs <= ex.n_samples // 2, "excitation.n_freqs",
                    f"in [1, {named('excitation.n_samples')} / 2 = {ex.n_samples // 2}]", ex.n_freqs)  # fmt: skip


@owns("data.Ts", "data.min_samples", "data.despike")
def check_record_file(d: DataCfg) -> None:
    """How a record file is read (`data.Ts`, `data.min_samples`, `data.despike`): the offline stage's and
    validate-model's."""
    require(d.Ts is None or d.Ts > 0, "data.Ts", "> 0 (or null: from the time column)", d.Ts)
    require(d.min_samples >= 3, "data.min_samples", ">= 3", d.min_samples)
    require(d.despike is None or d.despike > 0, "data.despike", "> 0 (output units) or null", d.despike)


@owns("data.batch_size", "data.y_tol_frac", "data.u_tol", "data.split")
def check_data(d: DataCfg) -> None:
    """How the stage splits and batches its data, and condition (27)'s tolerances; the record file's settings
    (`check_record_file`)."""
    check_record_file(d)
    require(d.batch_size >= 1, "data.batch_size", ">= 1", d.batch_size)
    require(d.y_tol_frac >= 0, "data.y_tol_frac", ">= 0", d.y_tol_frac)
    require(d.u_tol >= 0, "data.u_tol", ">= 0", d.u_tol)
    require(all(f > 0 for f in d.split) and abs(sum(d.split) - 1) < 1e-9, "data.split",
            "three positive fractions (train, validation, test) that sum to 1", d.split)  # fmt: skip


@owns("model.echo", "model.echo_u_lags", "model.echo_y_lags", "model.echo_estimate")
def check_model(m: ModelCfg) -> None:
    """The echo settings, and the search space of the polynomial (`check_poly`) where it is the kind. The
    network's lags, width and activation are its constructor's (`build.narx_model`)."""
    require(m.echo in ECHO_MODES, "model.echo", f"one of {ECHO_MODES}", m.echo)
    eu, ey = m.echo_u_lags, m.echo_y_lags
    require(len(set(eu)) == len(eu) and all(is_count(i, 0) for i in eu), "model.echo_u_lags",
            "distinct integers >= 0", eu)  # fmt: skip
    require(bool(ey) and len(set(ey)) == len(ey) and all(is_count(j, 1) for j in ey), "model.echo_y_lags",
            "one or more distinct integers >= 1", ey)  # fmt: skip
    ee = m.echo_estimate
    positive = ("max_delay_fraction", "min_cycles", "max_cycles", "min_gain", "diff_step", "track_f_scale",
                "coarse_xatol", "coarse_ftol")  # fmt: skip
    for key in positive:
        require(getattr(ee, key) > 0, f"model.echo_estimate.{key}", "> 0", getattr(ee, key))
    counts = ("check_order", "stride", "n_refine", "polish_stride", "max_nfev", "track_window", "n_track_omega",
              "track_draws", "track_rounds")  # fmt: skip
    for key in counts:
        require(is_count(getattr(ee, key), 1), f"model.echo_estimate.{key}", "an integer >= 1", getattr(ee, key))
    low = named("model.echo_estimate.min_cycles")
    require(ee.min_cycles < ee.max_cycles, "model.echo_estimate.max_cycles", f"> {low}", ee.max_cycles)
    require(0 <= ee.min_zeta < 1, "model.echo_estimate.min_zeta", "in [0, 1)", ee.min_zeta)
    if "poly" in MODEL_KIND_KEYS.get(m.kind, ((), ""))[0]:
        check_poly(m.poly)


@owns("model.poly")
def check_poly(cfg: PolyCfg) -> None:
    """`model.poly` in range."""
    minima = {"degree": 1, "max_u_lag": 0, "max_y_lag": 1, "max_terms": 1, "els_iterations": 1, "noise_passes": 0,
              "output_error_evaluations": 1, "output_error_step": 1, "cv_folds": 2, "cv_repeats": 1}  # fmt: skip
    for name, lo in minima.items():
        require(is_count(getattr(cfg, name), lo), f"model.poly.{name}", f"an integer >= {lo}", getattr(cfg, name))
    require(cfg.degree <= 3, "model.poly.degree", "1, 2 or 3", cfg.degree)
    require(cfg.selection in POLY_SELECTIONS, "model.poly.selection", f"one of {POLY_SELECTIONS}", cfg.selection)
    number = isinstance(cfg.cv_se, int | float) and not isinstance(cfg.cv_se, bool)
    require(number and cfg.cv_se >= 0, "model.poly.cv_se", "a number >= 0", cfg.cv_se)
    st = cfg.stability
    require(st.bound is None or (isinstance(st.bound, int | float) and st.bound > 0), "model.poly.stability.bound",
            "a number > 0 or null", st.bound)  # fmt: skip
    counts = {"block": st.block, "levels": st.levels, "shuffles": st.shuffles,
              **{f"holds[{i}]": h for i, h in enumerate(st.holds)}}  # fmt: skip
    for name, v in counts.items():
        require(is_count(v, 1), f"model.poly.stability.{name}", "an integer >= 1", v)
    require(0 <= cfg.parsimony < 1, "model.poly.parsimony", "in [0, 1)", cfg.parsimony)
    oe = cfg.output_error
    require(isinstance(oe, bool), "model.poly.output_error", "true or false", oe)
    mz = cfg.max_zero
    require(mz is None or (isinstance(mz, int | float) and not isinstance(mz, bool) and 0 < mz < math.inf),
            "model.poly.max_zero", "a number > 0 or null", mz)  # fmt: skip
    lags, ulags = list(cfg.noise_lags), list(cfg.noise_u_lags)
    require(all(is_count(j, 1) for j in lags) and len(set(lags)) == len(lags), "model.poly.noise_lags",
            "distinct integers >= 1", lags)  # fmt: skip
    if ulags and not lags:
        refuse("model.poly.noise_u_lags", f" = {ulags} needs noise terms: {named('model.poly.noise_lags')} is empty")
    in_range = all(is_count(i, 0) and i <= cfg.max_u_lag for i in ulags) and len(set(ulags)) == len(ulags)
    top = f"{named('model.poly.max_u_lag')} = {cfg.max_u_lag}"
    require(in_range, "model.poly.noise_u_lags", f"distinct input lags in 0..{top}", ulags)


@owns(
    "controller.training",
    "controller.fallback",
    "controller.retries",
    "controller.max_loop_radius",
    "controller.standardize",
)
def check_controller(c: ControllerCfg) -> None:
    """How the inverse controller is trained and accepted; its structure is its constructor's
    (`build.fuzzy_controller`)."""
    require(c.training in TRAININGS, "controller.training", f"one of {TRAININGS}", c.training)
    require(c.fallback in (*TRAININGS, None), "controller.fallback", f"one of {TRAININGS} or null", c.fallback)
    require(c.retries >= 0, "controller.retries", ">= 0", c.retries)
    require(isinstance(c.standardize, bool), "controller.standardize", "true or false", c.standardize)
    radius = c.max_loop_radius
    require(radius is None or (not isinstance(radius, bool) and 0 < radius < math.inf), "controller.max_loop_radius",
            "a positive number or null", radius)  # fmt: skip


@owns("threads", "cache_dir", "model.u_lags", "model.y_lags", "controller.p", "controller.q")
def check_offline(off: OfflineCfg, Ts: float | None, cache_used: bool) -> None:
    """The `offline:` node of a command that trains or loads the stage: each section, the torch threads, the cache
    folder (`cache_used`: where the command keeps the stage there), and the lags against the data's parts.

    `Ts`: the period the stage is identified at (None: several, as in ts-analysis)."""
    shared(arg.integer, off.threads, "threads", 1, MAX_THREADS)
    require(bool(off.cache_dir.strip()), "cache_dir", "a folder (empty would write into the working directory)",
            off.cache_dir)  # fmt: skip
    if cache_used:
        try:
            check_creatable(Path(off.cache_dir))
        except PermissionError as exc:
            refuse("cache_dir", f": {exc}")
    check_data(off.data)
    check_model(off.model)
    check_controller(off.controller)
    if off.data.path:  # the records' lengths are checked when they are read; no excitation
        return
    check_excitation(off.excitation, Ts)
    n = off.excitation.n_samples
    part = int(n * min(off.data.split))
    lags = {"model.u_lags": max(off.model.u_lags, default=0), "model.y_lags": max(off.model.y_lags, default=0),
            "controller.p": off.controller.p, "controller.q": off.controller.q}  # fmt: skip
    key, longest = max(lags.items(), key=lambda kv: kv[1])
    require(longest < part // 2, key, f"a lag below half the smallest data part ({part} samples of "
            f"{named('excitation.n_samples')} = {n} x {named('data.split')})", longest)  # fmt: skip


def offline_unused(off: OfflineCfg, trains_controller: bool) -> dict[str, str]:
    """The keys of the `offline:` node (relative to it) a stage so configured does not read, each with why.

    `trains_controller`: false where the stage's product is the model alone (ts-analysis)."""
    out: dict[str, str] = {}
    model = off.model
    if off.data.path:
        why = "offline.data.path identifies the plant model from the record: no excitation, no controller"
        out |= {"excitation": why, "controller": why}
        if model.echo != "estimate":
            out["model.echo"] = ("a measured record has no plant to give the delay schedule (offline.model.echo="
                                 "estimate looks for it in the record)")  # fmt: skip
    else:
        why = "offline.data.path is null: the plant is simulated"
        out |= {f"data.{k}": why for k in ("columns", "Ts", "min_samples", "despike")}
        kind = off.excitation.kind
        out |= {f"excitation.{k}": f"offline.excitation.kind={kind} does not read it"
                for ks in EXCITATION_KEYS.values() for k in ks if k not in EXCITATION_KEYS.get(kind, ks)}  # fmt: skip
    if model.echo != "estimate":
        out["model.echo_estimate"] = f"offline.model.echo={model.echo} does not look for the echo in the record"
    reads, why = MODEL_KIND_KEYS.get(model.kind, (None, ""))  # a plug-in kind's keys: its own business
    out |= {f"model.{k}": why for ks, _ in MODEL_KIND_KEYS.values() for k in ks if reads is not None and k not in reads}
    if "poly" in (reads or ()) and (off.data.path or not trains_controller):
        out["model.poly.max_zero"] = "no controller is trained on this model, so it need not be invertible"
    return out


__all__ = ["ConfigError", "check_controller", "check_model", "check_offline", "check_poly", "check_record_file"]
