"""`online.backend`: the C step's run statistics are the Python step's, its library is built once, and an
unknown backend is refused in one line."""

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

import narmax_ctrl.cli  # noqa: F401  registers the schemas
from narmax_ctrl import export_c
from narmax_ctrl.closed_loop import TimeGrid, run
from narmax_ctrl.config import ConfigError, unused_keys, validate
from narmax_ctrl.models import FuzzyController, NarxPlant
from narmax_ctrl.online import AdaptivePredictive, Case3Settings
from narmax_ctrl.plants import BuckConverter
from narmax_ctrl.signals import Sine

needs_cc = pytest.mark.skipif(export_c.compiler() is None, reason="no C compiler (gcc or cc) on PATH")


def small_case3() -> AdaptivePredictive:
    """Case 3 around small untrained models (no offline stage to train); the noise estimate short enough for
    Theorem 4 to start within the runs."""
    torch.manual_seed(0)
    model = NarxPlant(y_lags=(1, 2)).double()
    with torch.no_grad():
        model.hidden.weight.mul_(0.3)
    ctrl = FuzzyController(M=5, generator=torch.Generator().manual_seed(1)).double()
    return AdaptivePredictive(1e-4, model, ctrl, Case3Settings(noise_tau=50), (-1.0, 1.0), 0.05, 8.0)


@needs_cc
def test_c_step_reports_the_python_steps_statistics(tmp_path):
    grid = TimeGrid(1e-4, 1e-4, 0.1)
    py, c = small_case3(), export_c.CStep(small_case3(), build_dir=tmp_path)
    a, b = (run(BuckConverter(1e-4), k, Sine(), grid, -1.0, 1.0, 1e3) for k in (py, c))
    assert np.max(np.abs(a.u - b.u)) < 1e-9
    assert c.summary() == py.summary() and py.summary()["theorem4_updates"] > 0


@needs_cc
def test_the_library_is_built_once(tmp_path):
    first = export_c.CStep(small_case3(), build_dir=tmp_path)
    lib = first._dir / "libnarmax_ctrl.so"
    stamp = lib.stat().st_mtime_ns
    second = export_c.CStep(small_case3(), build_dir=tmp_path)
    assert second._dir == first._dir and lib.stat().st_mtime_ns == stamp
    assert [p.name for p in tmp_path.iterdir()] == [first._dir.name]  # no half-built folder left


def config(*overrides: str):
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        return OmegaConf.to_object(compose("run_online", overrides=list(overrides)))


def test_backend_defaults_to_auto_and_an_unknown_one_is_refused():
    assert config().online.backend == "auto"
    with pytest.raises(ConfigError, match="online.backend must be 'auto', 'python' or 'c'") as exc:
        validate(config("online.backend=numba"))
    assert "\n" not in str(exc.value)


def test_c_dtype_is_unused_where_the_python_step_runs():
    assert "online.c_dtype" in unused_keys(config("online.backend=python"))
    assert "online.c_dtype" in unused_keys(config("case=pi"))
    assert "online.c_dtype" not in unused_keys(config())
