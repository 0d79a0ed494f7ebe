"""Batched Case 3 runs: the same numbers as one-by-one runs; what cannot share a batch is refused."""

import json
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf
from support import SMALL, cli

import narmax_ctrl.cli  # noqa: F401  registers the schemas
from narmax_ctrl import batch, export_c
from narmax_ctrl.config import ConfigError
from narmax_ctrl.experiment import run_online

pytestmark = pytest.mark.skipif(export_c.compiler() is None, reason="no C compiler (gcc or cc) on PATH")


@pytest.fixture
def cache(stages) -> Path:
    """The shared cache: the default stage (trained once per session) and the small one."""
    stages.run("default")
    stages.run("small")
    return stages.cache


def load(cache: Path, *overrides: str, small: bool = True):
    """A run-online configuration; `small=False`: the default (well-trained) offline stage."""
    ov = [*(SMALL if small else []), f"offline.cache_dir={cache}", "duration=0.25", "log.tensorboard=false", *overrides]
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        return OmegaConf.to_object(compose("run_online", overrides=ov))


def test_batched_equals_one_by_one(tmp_path, cache):
    """With the default offline stage (a badly trained small one makes the loop nearly chaotic, where
    last-bit differences between NumPy's and C's summation orders grow)."""
    robust = [
        load(cache, "case.alpha_X=0.1", small=False),
        load(cache, "case.leak=3e-3", "case.Ki_X=20", small=False),
        load(cache, "case.trust_radius=0.01", "case.dead_zone=1", "case.learn_band=0.5", small=False),
    ]
    paper = [load(cache, "case=case3_paper", "case.K1=0.05", small=False),
             load(cache, "case=case3_paper", "case.alpha_C=0.2", "case.alpha_P=0.05", small=False),
             load(cache, "case=case3_paper", "case.Ki_X=20", "case.switch_k=3", small=False)]  # fmt: skip
    for cfgs in (robust, paper):
        results, wall = batch.run_batch(cfgs, tmp_path / "c")
        for c, r in zip(cfgs, results, strict=True):
            m = run_online(c, tmp_path / "single")
            assert r["sum_abs_e"] == pytest.approx(m["sum_abs_e"], rel=1e-9)
            assert r["max_abs_e_after_first_period"] == pytest.approx(m["max_abs_e_after_first_period"], rel=1e-9)
            assert r["u_max"] == pytest.approx(m["u_max"], rel=1e-9)
        assert results[0]["sum_abs_e"] != results[1]["sum_abs_e"] and wall > 0


@pytest.mark.parametrize(
    "other,why",
    [(["seed=1"], "offline stage differs"), (["scenario=mismatch"], "plant changes differ"),
     (["case.predictive=p"], "case.predictive differs"), (["case.teach=u_X"], "case.teach differs"),
     (["case=pi"], "case=case3")],
)  # fmt: skip
def test_what_cannot_share_a_batch_is_refused(tmp_path, cache, other, why):
    with pytest.raises(ConfigError, match=why):
        batch.run_batch([load(cache), load(cache, *other)], tmp_path / "c")


def test_run_batch_command(tmp_path, cache):
    out = tmp_path / "out"
    p = cli("run-batch", *SMALL, f"offline.cache_dir={cache}", "duration=0.1", "case.alpha_X=0.1,0.3",
            "case.leak=1e-3,3e-3", "--out", str(out), cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    jobs = [json.loads(f.read_text()) for f in out.glob("*/metrics.json")]
    assert len(jobs) == 4 and len({j["sum_abs_e"] for j in jobs}) == 4
    assert "x real time" in p.stdout + p.stderr and (out / "batch.md").is_file()
