"""Output folders and files under faults: odd run-folder values, a full disk, a refused run in a reused folder,
sizes out of reach, an export that would ship an unaccepted controller."""

import errno
import json
import os

import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf
from support import cli

import narmax_ctrl.cli  # noqa: F401  registers the schemas
from narmax_ctrl import artifacts, experiment
from narmax_ctrl.config import ConfigError

QUICK = ["case=pi", "duration=0.05", "log.tensorboard=false", "log.figures=false"]


def test_an_empty_run_folder_is_refused_before_anything_is_written(tmp_path):
    p = cli("run-online", *QUICK, "hydra.run.dir=", cwd=tmp_path)
    assert p.returncode == 2 and "hydra.run.dir is empty" in p.stderr and "Traceback" not in p.stderr
    assert list(tmp_path.iterdir()) == []  # not even ./outputs


def test_an_unwritable_run_folder_creates_nothing(tmp_path):
    (tmp_path / "afile").write_text("x")
    p = cli("run-online", *QUICK, f"hydra.run.dir={tmp_path}/afile/run", cwd=tmp_path)
    assert p.returncode == 2 and "is a file" in p.stderr and "Traceback" not in p.stderr
    assert sorted(q.name for q in tmp_path.iterdir()) == ["afile"]


def test_quoted_and_interpolated_run_folders_are_the_folders_hydra_makes(tmp_path):
    p = cli("run-online", *QUICK, f"hydra.run.dir='{tmp_path}/with space'", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert (tmp_path / "with space" / "metrics.json").is_file()
    assert not any("'" in q.name for q in tmp_path.iterdir())  # no folder named with the quotes
    p = cli("run-online", *QUICK, f"hydra.run.dir={tmp_path}/" + "${now:%Y}", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    years = [q for q in tmp_path.iterdir() if q.name.isdigit() and len(q.name) == 4]
    assert len(years) == 1 and (years[0] / "metrics.json").is_file()
    assert not any("$" in q.name for q in tmp_path.iterdir())  # no literal ${now...} folder


def test_a_refused_run_in_a_reused_folder_is_not_taken_for_the_older_result(tmp_path):
    run = tmp_path / "run"
    assert cli("run-online", *QUICK, f"hydra.run.dir={run}", cwd=tmp_path).returncode == 0
    p = cli("run-online", *QUICK, "plant.Ts=-1", f"hydra.run.dir={run}", cwd=tmp_path)
    assert p.returncode == 2 and "plant.Ts must be > 0" in (run / artifacts.REFUSED).read_text()
    p = cli("compare", str(run), cwd=tmp_path)
    assert p.returncode != 0 and "its last run was refused" in p.stdout + p.stderr
    assert cli("run-online", *QUICK, f"hydra.run.dir={run}", cwd=tmp_path).returncode == 0  # the next run works
    assert not (run / artifacts.REFUSED).exists()
    assert cli("compare", str(run), cwd=tmp_path).returncode == 0


def test_write_outputs_keeps_the_metrics_when_a_large_file_does_not_fit(tmp_path):
    def full() -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    written = []
    with pytest.raises(OSError, match="trajectory.npz could not be written .* metrics.json is kept"):
        artifacts.write_outputs(tmp_path, {"sum_abs_e": 1.5}, {"trajectory.npz": full,
                                                                "figures": lambda: written.append(1)})  # fmt: skip
    assert written == [1]  # the others were still tried
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m == {"sum_abs_e": 1.5, "unwritten": ["trajectory.npz"]}


def test_a_full_disk_during_a_run_is_one_line_and_keeps_the_metrics(tmp_path):
    env = os.environ | {"PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    # sitecustomize runs in the child: every npz write fails as on a full disk
    (tmp_path / "sitecustomize.py").write_text(
        "import errno, os\nimport narmax_ctrl.artifacts as a\n"
        "def full(*args, **kw):\n    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))\n"
        "a.write_npz = full\n"
    )
    run = tmp_path / "run"
    p = cli("run-online", *QUICK, f"hydra.run.dir={run}", cwd=tmp_path, env=env)
    out = p.stdout + p.stderr
    assert p.returncode == 2 and "No space left on device" in out and "Traceback" not in out
    m = json.loads((run / "metrics.json").read_text())
    assert m["unwritten"] == ["trajectory.npz"] and m["sum_abs_e"] > 0


def test_sizes_out_of_reach_are_refused_before_allocation(tmp_path):
    p = cli("train-offline", "offline.model.kind=network", "offline.model.hidden=100000",
            f"hydra.run.dir={tmp_path / 'off'}", f"offline.cache_dir={tmp_path / 'cache'}", "log.progress=false",
            cwd=tmp_path)  # fmt: skip
    out = p.stdout + p.stderr
    assert p.returncode == 2 and "GiB of training arrays" in out and "Traceback" not in out
    p = cli("run-batch", "duration=1e5", "case.alpha_X=0.1,0.2", "--out", str(tmp_path / "b"), cwd=tmp_path)
    out = p.stdout + p.stderr
    assert p.returncode == 2 and "GiB of batch arrays" in out and "Traceback" not in out
    for kind in ("network", "polynomial"):  # the record itself, before it is simulated
        p = cli("train-offline", "offline.excitation.n_samples=100000000000", f"offline.model.kind={kind}",
                f"hydra.run.dir={tmp_path / kind}", f"offline.cache_dir={tmp_path / 'cache'}",
                cwd=tmp_path)  # fmt: skip
        out = p.stdout + p.stderr
        assert p.returncode == 2 and "excitation.n_samples" in out and "GiB of identification data" in out
        assert "Traceback" not in out
    p = cli("train-offline", "offline.model.kind=polynomial", "offline.model.poly.max_y_lag=400",
            "offline.model.poly.degree=3", f"hydra.run.dir={tmp_path / 'poly'}",
            f"offline.cache_dir={tmp_path / 'cache'}", cwd=tmp_path)  # fmt: skip
    out = p.stdout + p.stderr
    assert p.returncode == 2 and "GiB of candidate matrices" in out and "Traceback" not in out


@pytest.mark.slow
def test_export_refuses_an_unaccepted_controller_and_keeps_training_outputs_out_of_the_firmware(tmp_path, stages):
    """The tank's small-budget controller fails its structure check: refused, unless allowed; either way the
    offline stage (trained along the way where the cache lacks it) stays out of the C files. run-online warns."""
    common = stages.overrides("tank_small")
    stages.run("tank_small")
    fw = tmp_path / "firmware"
    p = cli("export-c", *common, f"export.out_dir={fw}", f"hydra.run.dir={tmp_path / 'run1'}", cwd=tmp_path)
    out = p.stdout + p.stderr
    assert p.returncode == 2 and "failed its structure check" in out and "Traceback" not in out
    assert not fw.exists() or not any(fw.iterdir())
    p = cli("export-c", *common, f"export.out_dir={fw}", "export.allow_unaccepted=true",
            f"hydra.run.dir={tmp_path / 'run2'}", cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    assert {q.name for q in fw.iterdir()} <= {"narmax_ctrl.c", "narmax_ctrl.h", "narmax_ctrl_config.h",
                                             "narmax_ctrl_weights.h", "export.json"}  # fmt: skip
    # run-online uses the same (cached) stage, and says that its controller failed the check
    p = cli("run-online", *common, "duration=60", "log.tensorboard=false", "log.figures=false",
            f"hydra.run.dir={tmp_path / 'run3'}", cwd=tmp_path)  # fmt: skip
    out = p.stdout + p.stderr
    assert p.returncode == 0 and "reusing" in out, out
    assert out.count("failed its structure check (S = ") == 1 and "may track poorly" in out


def test_export_checks_the_structure_it_was_given(tmp_path, monkeypatch):
    """Unit: the refusal depends on the offline check alone (a stub controller carrying a failed check)."""

    class Stub:
        def __init__(self) -> None:
            self.structure_check = {"accepted": False, "sum_past_u_sensitivity": 0.9, "inverse_gain_ratio": 0.1}

    monkeypatch.setattr(experiment, "case3", lambda cfg, out, **_: Stub())
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfg = OmegaConf.to_object(compose("export_c"))
    with pytest.raises(ConfigError, match="S = 0.900, b0 du/dy = 0.100"):
        experiment.export(cfg, tmp_path / "fw", tmp_path / "run")
