"""Robust online learning on the trained offline stage: each protection against the failure it prevents.

The failures are real ones of the unprotected feedback-error learning (Theorem 4), found on the
black-box network offline stage of seed 1 (paper scenario, `offline.model.echo=off`): without leakage the
learned feed-forward runs away within 4 s; the leakage or the trust region keeps it bounded. The other
checks run on the default stage (the polynomial with the plant's echo): the 30 s run does not drift,
learning beats frozen, the start-up handling helps. All on the reference (Python) online step.
"""

from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

import narmax_ctrl.cli  # noqa: F401  registers the schemas
from narmax_ctrl.experiment import run_online

pytestmark = pytest.mark.study
HALF = 5000  # samples in half a second on the 1e-4 reporting grid


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("cache")


def run(tmp_path: Path, cache: Path, *overrides: str) -> tuple[dict, np.ndarray]:
    ov = [f"offline.cache_dir={cache}", "log.tensorboard=false", "log.figures=false", "log.progress=false",
          "online.backend=python", *overrides]  # fmt: skip
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfg = OmegaConf.to_object(compose("run_online", overrides=ov))
    out = tmp_path / "_".join(o.replace("=", "-") for o in overrides)
    m = run_online(cfg, out)
    e = np.abs(np.load(out / "trajectory.npz")["e"])
    return m, e.reshape(-1, HALF).sum(axis=1)


def test_leakage_and_trust_region_stop_the_burst(tmp_path, cache):
    """On the black-box network stage (`offline.model.kind=network offline.model.echo=off`), where the failure was
    found: the learning there teaches the feed-forward the echo the model lacks, and without a protection the error
    creeps up and bursts (seed 1, half-second sums 3.8, 4.1, 5.9, 8.0, 10.1, 12.0, 13.6, 17.1 over 4 s; seed 2
    the same until 25.3, then 26,895). Without leakage the black-box polynomial stage of seed 1 creeps too
    (half-second sums 5.1, 3.5, 5.1, 6.5, 8.1, 9.2: 37.4 over 3 s, 7.5 with it)."""
    net = ("offline.model.kind=network", "offline.model.echo=off", "seed=1", "duration=4")
    _, bare = run(tmp_path, cache, *net, "case.leak=0")
    assert bare[-1] > 3 * bare[0]  # the failure: the unprotected learning runs away
    for protection in ("case.leak=1e-3", "case.trust_radius=0.01"):
        extra = () if protection == "case.leak=1e-3" else ("case.leak=0",)
        m, halves = run(tmp_path, cache, *net, protection, *extra)
        after = halves[1:]  # after the start-up's half-second
        assert after.max() < 1.5 * after.min() + 1.0, protection  # bounded: no half-second sum runs away
        assert halves[-1] < 0.5 * bare[-1] and m["u_saturated_fraction"] == 0.0, protection


def test_default_learning_does_not_drift_over_30_s(tmp_path, cache):
    """Ten periods of the load uncertainty: the last 3 s no worse than 1.5x the first, no burst."""
    m, halves = run(tmp_path, cache, "seed=1", "duration=30")
    threes = halves.reshape(-1, 6).sum(axis=1)
    assert not m["diverged"] and threes[-1] <= 1.5 * threes[0]
    assert halves[1:].max() <= 3 * halves[1:].min()


def test_learning_beats_the_frozen_controller_and_the_paper_preset(tmp_path, cache):
    on, _ = run(tmp_path, cache, "seed=1", "duration=1")
    off, _ = run(tmp_path, cache, "seed=1", "duration=1", "case.adapt=false")
    paper, _ = run(tmp_path, cache, "seed=1", "duration=1", "case=case3_paper")
    # measured: learning 1.05 and the paper's online stage 2.85 (with the echo in the model it is stable too);
    # the frozen controller more than 5x the learning
    assert on["sum_abs_e"] < 0.2 * off["sum_abs_e"] and on["max_abs_e_after_first_period"] < 0.001
    assert on["sum_abs_e"] < 0.5 * paper["sum_abs_e"]
    assert on["controller"]["theorem4_updates"] > 0 and off["controller"]["theorem4_updates"] == 0


def test_dead_zone_keeps_learning_level_with_off_in_heavy_noise(tmp_path, cache):
    """Noise 0.05 V, seed 0, 3 s (the default least-squares offline model): learning without the dead zone
    follows the noise and loses to the frozen controller; with `dead_zone=3` (the default) it never moves the
    controller and is not worse (measured 1,474.6 and 1,468.0 against 1,468.0 frozen)."""
    noisy = ("plant.noise_std=0.05", "duration=3")
    off, _ = run(tmp_path, cache, *noisy, "case.adapt=false")
    on, _ = run(tmp_path, cache, *noisy, "case.dead_zone=3")
    bare, _ = run(tmp_path, cache, *noisy, "case.dead_zone=0")
    assert bare["sum_abs_e"] > 1.002 * off["sum_abs_e"]  # the failure the dead zone is for
    assert on["sum_abs_e"] <= off["sum_abs_e"]


def test_keep_backlog_lets_learning_beat_the_frozen_controller_on_a_step(tmp_path, cache):
    """A step from 0 to 10 V, seed 0, 1 s: when learning starts after the jump's hold and the dead zone's wait,
    the integral holds the start's correction. Taught at once (`case.keep_backlog=false`), the feed-forward
    overshoots and the loop loses to the frozen controller (measured 18.73 against 18.61); left to the
    integral, learning wins (18.44)."""
    step = ("scenario.reference.kind=step", "scenario.reference.step_initial=0", "scenario.reference.step_final=10",
            "duration=1")  # fmt: skip
    frozen, _ = run(tmp_path, cache, *step, "case.adapt=false")
    kept, _ = run(tmp_path, cache, *step)
    taught, _ = run(tmp_path, cache, *step, "case.keep_backlog=false")
    assert taught["sum_abs_e"] > frozen["sum_abs_e"]  # the failure keep_backlog is for
    assert kept["sum_abs_e"] < frozen["sum_abs_e"]


def start_up(tmp_path: Path, cache: Path, *overrides: str) -> np.ndarray:
    """|e| over the first 0.25 s of the physical scenario (12 + 4 sin 30t from rest), offline seed 0."""
    ov = [f"offline.cache_dir={cache}", "log.tensorboard=false", "log.figures=false", "log.progress=false",
          "online.backend=python", "scenario=physical", "duration=0.25", "seed=0", *overrides]  # fmt: skip
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfg = OmegaConf.to_object(compose("run_online", overrides=ov))
    out = tmp_path / ("start" + "_".join(o.replace("=", "-") for o in overrides))
    run_online(cfg, out)
    return np.abs(np.load(out / "trajectory.npz")["e"])


def test_jump_hold_keeps_the_start_up_out_of_the_feed_forward(tmp_path, cache):
    """The start onto 12 V on a black-box model (`offline.model.echo=off`): learning at once, with the start's
    integral taught (`case.keep_backlog=false`), teaches the feed-forward the missing delayed echo, which it must
    unlearn when the echo arrives 10 ms later (15.9 against 11.6 held over the echo's window). Held for 20 ms
    (`case.jump_hold=0.02`: a black-box model knows no echo, so its default hold is 0), the loop is the frozen
    one until then; the default `keep_backlog` alone, without the hold, comes within 1 % of it (11.5). The dead
    zone is off: its wait for the noise estimate (50 ms) would hold the start as well."""
    first_50ms, echo = slice(0, 500), slice(100, 200)
    bb = ("offline.model.echo=off", "case.soft_start=0", "case.dead_zone=0")
    taught = start_up(tmp_path, cache, *bb, "case.jump_hold=0", "case.keep_backlog=false")
    kept = start_up(tmp_path, cache, *bb, "case.jump_hold=0")
    frozen = start_up(tmp_path, cache, *bb, "case.adapt=false")
    held = start_up(tmp_path, cache, *bb, "case.jump_hold=0.02")
    assert np.array_equal(held[:200], frozen[:200])  # nothing learned during the hold
    assert taught[echo].sum() > 1.2 * held[echo].sum()  # the failure
    assert held[first_50ms].sum() < 0.95 * taught[first_50ms].sum()  # 51.4 against 63.8 measured
    assert kept[echo].sum() < 1.05 * held[echo].sum()
    assert held[2000:].sum() < 0.1 * frozen[2000:].sum()  # and it still learns afterwards


def test_soft_start_lowers_the_start_up_learning_or_frozen(tmp_path, cache):
    """The default one-period soft start against none on the physical scenario (errors scored against the raw
    reference), 1 s, offline seeds 0-4, the median: measured 18.0 against 26.3 learning, 30.8 against 32.3
    frozen (seed 0 is the one seed where the soft start costs: 18.0 against 13.3)."""
    for extra in ((), ("case.adapt=false",)):
        medians = []
        for soft in ((), ("case.soft_start=0",)):
            sums = [run(tmp_path, cache, "scenario=physical", "duration=1", f"seed={k}", *soft, *extra)[0]["sum_abs_e"]
                    for k in range(5)]  # fmt: skip
            medians.append(float(np.median(sums)))
        assert medians[0] < (0.8 if not extra else 1.0) * medians[1], (extra, medians)
