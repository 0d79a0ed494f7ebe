"""The offline cache key: what the stage reads changes it, nothing else does (no training)."""

import dataclasses
from typing import Any

import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

import narmax_ctrl.cli  # noqa: F401  registers the schemas
from narmax_ctrl.config import TrainOfflineConfig
from narmax_ctrl.offline import loop
from narmax_ctrl.offline.cache import config_hash
from narmax_ctrl.online import Case3Settings


def load(*overrides: str) -> TrainOfflineConfig:
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        return OmegaConf.to_object(compose("train_offline", overrides=list(overrides)))


@pytest.fixture(scope="module")
def polynomial() -> TrainOfflineConfig:
    return load()


@pytest.fixture(scope="module")
def network() -> TrainOfflineConfig:
    return load("offline.model.kind=network")


def changed(cfg: Any, key: str, value: Any) -> Any:
    """`cfg` with the dotted `key` set to `value`."""
    head, _, rest = key.partition(".")
    return dataclasses.replace(cfg, **{head: changed(getattr(cfg, head), rest, value) if rest else value})


NOT_READ = [
    ("offline.model.rlo.particles", 3),  # the network's
    ("offline.model.rlo.pso.variant", "constriction"),
    ("offline.model.hidden", 12),
    ("offline.model.u_lags", [0, 1]),
    ("offline.model.val_free_run", False),
    ("log.progress", False),
    ("offline.cache_dir", "elsewhere"),
    ("scenario.duration", 3.0),
    ("scenario.report_dt", 2e-4),
    ("scenario.name", "other"),
    ("scenario.load_step", [1.0, 4.0]),
    ("plant.name", "label"),
    ("offline.excitation.hold_min", 5),  # aprbs's: the default kind is blocks
    ("offline.excitation.f_max", 500.0),
    ("scenario.reference.step_final", 6.0),  # the default reference is a sine
    ("offline.data.min_samples", 100),  # a record's: the plant is simulated
]

READ = [
    ("offline.model.poly.degree", 3),
    ("offline.model.poly.max_zero", 0.5),
    ("offline.model.echo", "off"),
    ("offline.model.S_u", 2.0),
    ("offline.controller.M", 7),
    ("offline.controller.rlo.particles", 3),
    ("offline.controller.max_loop_radius", 0.95),
    ("offline.excitation.n_samples", 10_000),
    ("offline.excitation.block", 4.0),
    ("offline.excitation.kind", "aprbs"),
    ("offline.data.split", [0.5, 0.25, 0.25]),
    ("seed", 1),
    ("offline.threads", 2),
    ("plant.R_nom", 5.0),
    ("plant.Ts", 2e-4),
    ("scenario.u_max", 0.9),
    ("scenario.reference.amplitude", 10.0),
]


@pytest.mark.parametrize(("key", "value"), NOT_READ, ids=[k for k, _ in NOT_READ])
def test_a_key_the_polynomial_stage_does_not_read_leaves_the_hash(polynomial, key, value):
    assert config_hash(changed(polynomial, key, value)) == config_hash(polynomial)


@pytest.mark.parametrize(("key", "value"), READ, ids=[k for k, _ in READ])
def test_a_key_the_polynomial_stage_reads_changes_the_hash(polynomial, key, value):
    assert config_hash(changed(polynomial, key, value)) != config_hash(polynomial)


def test_the_network_reads_its_own_keys_and_not_the_polynomials(network, polynomial):
    assert config_hash(network) != config_hash(polynomial)
    for key, value in [("offline.model.rlo.particles", 3), ("offline.model.rlo.pso.variant", "constriction"),
                       ("offline.model.hidden", 12), ("offline.model.u_lags", [0, 1]),
                       ("offline.model.val_free_run", False)]:  # fmt: skip
        assert config_hash(changed(network, key, value)) != config_hash(network), key
    for key, value in [("offline.model.poly.degree", 3), ("offline.model.poly.max_zero", 0.5)]:
        assert config_hash(changed(network, key, value)) == config_hash(network), key


def test_the_loop_checks_gains_are_in_the_hash_while_it_runs(polynomial, monkeypatch):
    unchecked = changed(polynomial, "offline.controller.max_loop_radius", None)
    before = config_hash(polynomial), config_hash(unchecked)
    default = Case3Settings()
    monkeypatch.setattr(loop, "Case3Settings", lambda: dataclasses.replace(default, Kp_X=2 * default.Kp_X))
    assert config_hash(polynomial) != before[0]
    assert config_hash(unchecked) == before[1]  # no loop check: its gains are not read
