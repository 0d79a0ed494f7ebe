"""Typed schemas of the `offline:` node (Hydra structured configs): the stage's sections (`excitation`, `data`,
`model`, `controller`: what Steps 1-3 read), its torch threads and its cache folder. Every command that trains
or loads the offline stage holds one `OfflineCfg` as `offline` (`schema`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..model_defaults import FUZZY, NARX
from ..rlo_settings import PSOSettings, RLOSettings


@dataclass
class ExcitationCfg:
    """Identification input (Step 1); see `narmax_ctrl.excitation`.

    Amplitudes are in units of the plant's input scale and durations in units of its time scale
    (`narmax_ctrl.offline.scales`: what the plant states, else measured by a step probe), so the
    same defaults fit any plant; a `*_s` key given in seconds overrides its derived value.
    """

    kind: str = "blocks"  # blocks | aprbs | white | multisine | chirp
    n_samples: int = 20_000
    #: level bounds; null: the steady inputs the scenario's reference needs, widened by `margin`
    lo: float | None = None
    hi: float | None = None
    margin: float = 0.12  # x input scale
    # blocks: alternating slow (low-passed) and fast APRBS
    block: float = 8.0  # x time scale
    fast_hold_min: int = 1
    fast_hold_max: int = 10
    fast_amp: float | None = 0.1  # x input scale; null: fast levels anywhere in [lo, hi]
    slow_hold_min: float = 0.8  # x time scale
    slow_hold_max: float = 3.2  # x time scale
    lp_tau: float = 0.16  # x time scale
    #: the same in seconds (null: derived from the time scale)
    block_s: float | None = None
    slow_hold_min_s: float | None = None
    slow_hold_max_s: float | None = None
    lp_tau_s: float | None = None
    # aprbs
    hold_min: int = 1
    hold_max: int = 50
    # multisine / chirp
    f_min: float = 1.0
    f_max: float = 1000.0
    n_freqs: int = 30


@dataclass
class ColumnsCfg:
    """Which columns (CSV) or arrays (NPZ) of a record file hold what; null: the usual names
    (u / input, y / output, t / time / sampling_time; no record column: one record per file)."""

    u: str | None = None
    y: str | None = None
    t: str | None = None
    record: str | None = None  # an experiment id: every change starts a new record


@dataclass
class DataCfg:
    #: a measured record file (CSV with a header, or NPZ) to identify the plant model from; null: simulate the
    #: plant. `${dataset:buck_id.csv}` names a record shipped with the package (`narmax_ctrl.datasets`)
    path: str | None = None
    columns: ColumnsCfg = field(default_factory=ColumnsCfg)
    #: the sampling period of the record [s]; null: from its time column (checked uniform)
    Ts: float | None = None
    min_samples: int = 50  # per record
    #: single-sample spikes of a record's output larger than this (output units) are replaced by the median of
    #: the sample and its neighbours before the fit (records.despike); the test part is scored as measured.
    #: null: off. 0.5 V on the measured buck record (quantised to 0.2 V): experiment=buck_measured
    despike: float | None = None
    split: list[float] = field(default_factory=lambda: [0.6, 0.2, 0.2])  # train / validation / test, in time order
    batch_size: int = 256
    #: condition (27): the data's y range must reach the reference's extremes within this fraction of its span
    y_tol_frac: float = 0.05
    #: the needed steady inputs may lie this far outside the data's u range
    u_tol: float = 0.0


@dataclass
class PSOCfg:
    variant: str = "paper"  # paper (w = 1, c1 = c2 = 1, one random number per particle) | constriction
    v_max: float | None = PSOSettings.v_max  # velocity clamp per coordinate; null: none
    inertia: float | None = None  # null: the variant's value
    c1: float | None = None
    c2: float | None = None
    per_dimension: bool | None = None


@dataclass
class RLOCfg:
    """`narmax_ctrl.rlo.RLOSettings` (the defaults are its own) with the PSO variant by name."""

    particles: int = RLOSettings.particles
    iterations: int = RLOSettings.iterations
    epochs: int = RLOSettings.epochs  # BP epochs per particle and iteration
    lr: float = RLOSettings.lr
    rho: float = RLOSettings.rho
    mode: str = RLOSettings.mode  # baldwinian | lamarckian | multistart
    #: local convergence of the winner: L-BFGS iterations (lbfgs) or epochs (adam)
    final_epochs: int = RLOSettings.final_epochs
    final_optimizer: str = RLOSettings.final_optimizer  # lbfgs | adam
    final_lr_ratio: float = RLOSettings.final_lr_ratio  # adam: learning rate decays to lr * this
    pso: PSOCfg = field(default_factory=PSOCfg)


@dataclass
class StabilityCfg:
    """The free-run stability check of a selected polynomial model (`offline.stability`): the model is
    simulated on probe inputs a user can be expected to give and must stay within a bound."""

    #: the bound: the identification output's mean +/- this multiple of its range (max - min); null: no check.
    #: A stable model driven inside the record's input range stays near the record's output range (an
    #: overshoot of a step across the whole range adds at most about one range); a diverging one leaves it
    bound: float | None = 2.0
    #: probe `blocks`: the identification input cut into blocks of this many samples, in a shuffled order
    block: int = 25
    #: probe `steps`: this many levels evenly across the identification input's range, in a shuffled order
    levels: int = 8
    #: each level of the `steps` probe is held this many samples (one probe per hold)
    holds: list[int] = field(default_factory=lambda: [3, 20])
    #: shuffled orders of the `blocks` and `steps` probes (each a probe of its own)
    shuffles: int = 3
    seed: int = 0


@dataclass
class PolyCfg:
    """The polynomial NARMAX model's search space and estimation (`offline.structure`)."""

    #: how the model's size (and, by cross-validation, its degree and noise order) is chosen: `validation`
    #: (the shortest prefix of the selection order within `parsimony` of the best free run on the validation
    #: part), `cv` (blocked cross-validation of the free run on the training and validation parts,
    #: `offline.crossval`), `auto` (cv for a measured record, validation on a simulated plant, whose
    #: validation part comes from the same excitation as its training part)
    selection: str = "auto"
    #: blocks of the cross-validation (each is held out once)
    cv_folds: int = 5
    #: the cross-validation repeated with the cuts moved on by 1 / cv_repeats of a block each time
    cv_repeats: int = 3
    #: the one-standard-error rule: the simplest candidate whose mean fold score is within this many standard
    #: errors (of the best candidate's mean over the folds) of the best mean
    cv_se: float = 1.0
    stability: StabilityCfg = field(default_factory=StabilityCfg)

    #: 3 against 2: the nominal plant's free run 0.00003 against 0.00017 and the full plant's 0.0053 against
    #: 0.0056, but the measured record's cross-validation 0.320 against 0.240 and Case 3 level (docs/identification.md,
    #: "Degree 3")
    degree: int = 2
    max_u_lag: int = 3
    max_y_lag: int = 8
    max_terms: int = 30
    #: a larger model must beat the validation free run of the best smaller one by this fraction
    parsimony: float = 0.02
    #: lags j of the moving-average noise terms c_j e_{k-j}, estimated by extended least squares
    #: (empty: no noise model). 1-4: the measured buck record's held-out free run 0.27 (0.40 without)
    noise_lags: list[int] = field(default_factory=lambda: [1, 2, 3, 4])
    #: input lags i whose u_{k-i} multiplies each noise term (c_ij u_{k-i} e_{k-j}; need noise_lags). [0, 1] with
    #: degree 3 and noise_passes 2: 2 of 5 noisy nominal records pass every residual test (1 of 5 without;
    #: docs/identification.md, "Residual tests"); the measured one (single split, not despiked) 0.295 with [0]
    #: against 0.253 without
    noise_u_lags: list[int] = field(default_factory=list)
    #: forward selections repeated with the noise part projected out (offline.structure; 0: one selection).
    #: On the measured record's blocked cross-validation (20 folds, data.despike 0.5) 1 and 2 passes are worse
    #: (median free run 0.240 / 0.289 for 0 / 1; docs/identification.md, "The measured buck record")
    noise_passes: int = 0
    els_iterations: int = 10
    #: output error: the process coefficients by the training part's free-run error (`offline.structure`: the
    #: chosen model and prefixes of the order selected without `max_zero` refined, the bound tested on each; the
    #: noise model dropped). The right estimate for sensor noise; `validation.json` then tests the free-run
    #: residuals. Off by default, whatever the plant says of its noise: with 0.02 V on the nominal buck it
    #: passes every residual test on 7 of 10 seeds (least squares 1 of 10), but Case 3 does not gain from it
    #: (full plant, 0.02 V, 3 s, seeds 0-4: sum|e| within 1.2 % of least squares' either way) and the stage
    #: takes 2-4x as long; on the measured record the held-out free run is 0.300 with it against 0.265 without
    #: (docs/identification.md). Turn it on where the model itself must be unbiased under sensor noise
    output_error: bool = False
    #: the most model evaluations (free runs of the training part) of that refinement
    output_error_evaluations: int = 30
    #: with `output_error`, the refined models: the chosen one and every `output_error_step`-th prefix of the
    #: order selected without `max_zero` (the bound then tested on each refined model; offline.structure)
    output_error_step: int = 5
    #: the largest |zero| of the input polynomial sum_i (d yhat_k / d u_{k-i}) z^-i at every training row
    #: (the inverse controller's poles); a term that breaks it is not selected. Only where a controller is
    #: trained on the model (not for a measured record or in ts-analysis); null: unconstrained. 0.7: Case 3
    #: on the polynomial 6.7 against 390 unconstrained (paper, 3 s), level with 0.5 there and better on the
    #: physical scenario; at 0.9 seed 0 diverged (one training, before the controller retries; docs/identification.md)
    max_zero: float | None = 0.7


@dataclass
class EchoEstimateCfg:
    """`offline.model.echo: estimate`: the delayed output term of eq. (1b) found from the record
    (`offline.echo_estimate`)."""

    #: the longest delay scanned, as a fraction of the training part's samples
    max_delay_fraction: float = 0.05
    #: the no-echo ARX the echo must beat has input lags 0..check_order and output lags 1..check_order; fixed
    #: delays are scanned from check_order + 1 samples (a shorter one is an output lag of the model)
    check_order: int = 8
    #: the fixed-delay scan uses every `stride`-th training sample
    stride: int = 4
    #: periodic laws are looked for from `min_cycles` to `max_cycles` periods over the training part
    min_cycles: float = 0.5
    max_cycles: float = 10.0
    #: the delay track: the best fixed delay in windows of `track_window` training samples; periodic laws
    #: through it at `n_track_omega` frequencies, each from `track_draws` random triples of windows, a window
    #: within `track_f_scale` samples of a law counted for it,
    #: the best refined `track_rounds` times on their windows
    track_window: int = 64
    n_track_omega: int = 400
    track_draws: int = 200
    track_f_scale: float = 3.0
    track_rounds: int = 3
    #: the best `n_refine` laws moved by Nelder-Mead on every `polish_stride`-th training sample, its
    #: first simplex `simplex` wide ([tau0 in samples, tau1 / tau0, omega in rad/s, phi in rad]); then
    #: nonlinear least squares (finite-difference step `diff_step`); at most `max_nfev` evaluations each
    n_refine: int = 3
    polish_stride: int = 2
    simplex: list[float] = field(default_factory=lambda: [10.0, -0.2, 0.3, 0.2])
    #: those first polishes stop once the simplex is within `coarse_xatol` in every parameter and its residuals
    #: within `coarse_ftol` of the start's (only the best goes on)
    coarse_xatol: float = 1e-2
    coarse_ftol: float = 1e-4
    #: the best of them again on every training sample from a finer simplex
    fine_simplex: list[float] = field(default_factory=lambda: [1.0, -0.01, 0.005, 0.02])
    diff_step: float = 1e-3
    max_nfev: int = 400
    #: kept where the validation part's one-step residual or free run falls by at least this fraction against
    #: the least-squares ARX without an echo; otherwise "no echo found" and the model describes `y`
    min_gain: float = 0.1
    #: an echo whose gain is below this in magnitude is none (on a noise-free record the search's gains are
    #: relative to residuals near rounding)
    min_zeta: float = 0.01
    #: the periodic schedule instead of a fixed delay only where it lowers that residual by this fraction more
    min_gain_periodic: float = 0.05


@dataclass
class ModelCfg:
    """The plant model: `NarxPlant`, eq. (28) (`kind: network`) or `PolyNarx` (`kind: polynomial`)."""

    #: polynomial: terms and lags chosen from the data by forward selection (`poly`), coefficients by
    #: (extended) least squares; network: the paper's MLP on the lags below, trained by RLO. The
    #: polynomial fits the nominal plant 45x better (0.00017 against 0.0077) and its Case 3 is level or
    #: better on median over ten offline seeds (docs/identification.md, "The polynomial NARMAX model")
    kind: str = "polynomial"
    poly: PolyCfg = field(default_factory=PolyCfg)
    #: the plant's delayed output term `zeta y(t - tau(t))` (eq. (1b)) in the model, which then describes the
    #: undelayed output, on which Case 3 runs (`narmax_ctrl.echo`). `estimate` (the default: no plant
    #: internals): the schedule (fixed or `tau0 + tau1 sin(omega t + phi)`) and `zeta` found from the record
    #: alone (`offline.echo_estimate`, `echo_estimate`); "no echo found" -> the black-box model. `plant`: the
    #: grey-box option "known delay schedule" (`Plant.output_delay`; nothing where the plant has none).
    #: `off`: a black-box model of `y`. Figures: docs/identification.md, "The echo in the model"
    echo: str = "estimate"
    #: how `echo: estimate` looks for the echo
    echo_estimate: EchoEstimateCfg = field(default_factory=EchoEstimateCfg)
    #: the lags of the least-squares fit that estimates `zeta` (the output's own echo beside them)
    echo_u_lags: list[int] = field(default_factory=lambda: [0, 1, 2, 3])
    echo_y_lags: list[int] = field(default_factory=lambda: [1, 2])
    u_lags: list[int] = field(default_factory=lambda: list(NARX.u_lags))
    y_lags: list[int] = field(default_factory=lambda: list(NARX.y_lags))
    hidden: int = NARX.hidden
    activation: str = NARX.activation
    #: input and output scalers (31); null: 1 / the plant's input and output scales (the buck converter's:
    #: 1 and 1/24, the paper's values)
    S_u: float | None = None
    S_y: float | None = None
    #: RLO fitness: Xi_2 from the free-run (30) error on validation (true) or one-step (28) (false)
    val_free_run: bool = True
    rlo: RLOCfg = field(default_factory=RLOCfg)


@dataclass
class ControllerCfg:
    """`FuzzyController`, eqs. (6a), (7), (8), trained as an inverse of the plant."""

    p: int = FUZZY.p
    q: int = FUZZY.q
    n: int = FUZZY.n
    M: int = FUZZY.M
    width_floor: float = FUZZY.width_floor
    training: str = "specialized"  # specialized (through the frozen model) | direct (the paper's pairs, eq. (29))
    #: RLO trains on the data vectors centred and scaled entry by entry (the training part's mean and spread),
    #: folded into `C` and the centres after training: the same controller class, reached on oversampled
    #: plants too (docs/interpretation.md, "Scaled data vectors")
    standardize: bool = True
    #: while the trained controller fails its structure check, train it again from another swarm seed, at most
    #: this many times (0: once); the first accepted is kept, else the closest to accepted
    retries: int = 2
    #: when every training by `training` fails the check, train by this method too (as many times) and keep its
    #: first accepted controller; if none passes, the nearest of `training` stays. null (or = training): none
    fallback: str | None = "direct"
    #: also part of the check: the frozen Case 3 loop (the controller, Case 3's default PI correction and the
    #: model, linearised at each test row: offline.loop) has its oscillatory modes' radius below this at the
    #: 99th percentile of the rows. A controller passing the medians can leave a mode near 1 over part of the
    #: range (0.991 on one stage, whose loop then oscillated; at most 0.962 on eight good ones). null: not checked
    max_loop_radius: float | None = 0.97
    rlo: RLOCfg = field(default_factory=RLOCfg)


@dataclass
class StageCfg:
    """What the offline stage reads of the `offline:` node (`offline.OfflineSettings` holds it, with the run's
    seed and input bounds)."""

    excitation: ExcitationCfg = field(default_factory=ExcitationCfg)
    data: DataCfg = field(default_factory=DataCfg)
    model: ModelCfg = field(default_factory=ModelCfg)
    controller: ControllerCfg = field(default_factory=ControllerCfg)
    #: torch threads the stage trains on, whatever the machine or launcher: the split of torch's float
    #: reductions depends on it, and with it the trained stage (docs/offline_study.md). One is the fastest:
    #: the stage's tensors are small, and a second thread costs more to start than it saves (docs/performance.md)
    threads: int = 1


@dataclass
class OfflineCfg(StageCfg):
    """`offline:` the offline stage (Steps 1-3) train-offline trains and a Case 3 run starts from."""

    #: trained checkpoints are kept under <cache_dir>/<hash of what the stage reads>/ (`offline.cache`)
    cache_dir: str = "outputs/cache"
