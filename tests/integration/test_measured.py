"""Identification from a measured record (the shipped buck-converter data) and validate-model, through the CLI."""

import json

import numpy as np
import pytest
from support import cli

from narmax_ctrl.config import PolyCfg
from narmax_ctrl.records import dataset_path


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """train-offline of the shipped record through the console script, and what it printed."""
    root = tmp_path_factory.mktemp("measured")
    p = cli(
        "train-offline", "experiment=buck_measured", f"hydra.run.dir={root / 'off'}", "log.progress=false", cwd=root
    )
    assert p.returncode == 0, p.stdout + p.stderr
    return root, p.stdout + p.stderr


def test_train_offline_identifies_the_shipped_record_and_validates_on_its_test_part(trained):
    root, out = trained
    off = root / "off"
    m = json.loads((off / "metrics.json").read_text())
    assert m["records"] == [{"name": "buck_id", "n_samples": 1001, "Ts": pytest.approx(1e-5)}]
    assert 0 < m["free_run_nrmse"] < 1 and m["arx"]["free_run_nrmse"] > 0
    v = json.loads((off / "validation.json").read_text())
    assert v["fit_percent"] == pytest.approx(100 * (1 - m["free_run_nrmse"]))
    assert v["free_run_nrmse"] == pytest.approx(m["free_run_nrmse"])
    assert set(v["correlation"]["tests"]) == {"phi_ee", "phi_ue", "phi_e_eu", "phi_u2e", "phi_u2e2"}
    assert (off / "plant_model.pt").is_file() and not (off / "controller.pt").exists()
    assert m["model_selection"]["n_terms"] == len(m["model_selection"]["terms"]) >= 2  # model.kind auto: polynomial
    assert m["model_selection"]["max_zero"] is None  # no controller is trained: the fit is not constrained
    for fig in ("model_fit", "correlation"):
        assert (off / "figures" / f"{fig}.png").stat().st_size > 5000
    assert "no controller" in out
    # the preset's data.despike: the one-sample spikes of more than 0.5 V before the test part's first
    # regressor, found here by a plain median of three, and none of the test part
    y = np.genfromtxt(dataset_path("buck_id.csv"), delimiter=",", names=True)["y"]
    M = max(PolyCfg().max_u_lag, PolyCfg().max_y_lag)
    end = M + round(0.6 * (1001 - M)) + round(0.2 * (1001 - M)) - M
    med = np.median(np.stack([y[:-2], y[1:-1], y[2:]]), axis=0)
    expect = [k + 1 for k in np.flatnonzero(np.abs(y[1:-1] - med) > 0.5) if k + 1 < end]
    assert m["despiked"] == {"threshold": 0.5, "samples": {"buck_id": expect}} and len(expect) == 6


def test_an_output_error_model_is_validated_on_its_free_run(tmp_path):
    """`model.poly.output_error`: the coefficients refined by the free-run error, the noise model dropped;
    validation.json (train-offline's and validate-model's, through the checkpoint) tests the free-run
    residuals. On the shipped record a refined prefix of 15 terms is kept: validation free run 0.193 -> 0.139
    measured (the test part 0.300, against the preset's 0.265)."""
    p = cli("train-offline", "experiment=buck_measured", "offline.model.poly.output_error=true",
            "offline.model.poly.selection=validation", f"hydra.run.dir={tmp_path / 'oe'}", "log.progress=false",
            cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    sel = json.loads((tmp_path / "oe" / "metrics.json").read_text())["model_selection"]
    assert sel["output_error"] and sel["noise_lags"] == []
    assert sel["val_free_run_nrmse_output_error"] < sel["val_free_run_nrmse_els"]
    assert json.loads((tmp_path / "oe" / "validation.json").read_text())["residuals"] == "free_run"
    p = cli("validate-model", f"offline_dir={tmp_path / 'oe'}", "experiment=buck_measured",
            f"hydra.run.dir={tmp_path / 'val'}", cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    assert json.loads((tmp_path / "val" / "validation.json").read_text())["residuals"] == "free_run"


def test_validate_model_on_the_test_part_reproduces_train_offlines_figures(trained, tmp_path):
    """The test part written out as its own file (with the model's leading samples): validate-model must give
    the free-run and one-step errors train-offline reported on it (the same predictions, an independent path;
    the noise terms' residuals restart at the file's start as they do at the test part's)."""
    root, _ = trained
    table = np.genfromtxt(dataset_path("buck_id.csv"), delimiter=",", names=True)
    sel = json.loads((root / "off" / "metrics.json").read_text())["model_selection"]
    m = max(sel["u_lags"] + sel["y_lags"])  # the chosen model's largest lag
    M = max(PolyCfg().max_u_lag, PolyCfg().max_y_lag)  # rows start after the largest candidate lag
    n_rows = 1001 - M
    first_test = M + round(0.6 * n_rows) + round(0.2 * n_rows)
    part = table[first_test - m :]
    csv = tmp_path / "test_part.csv"
    np.savetxt(csv, np.column_stack([part["sampling_time"], part["input"], part["y"]]), delimiter=",",
               header="sampling_time,input,y", comments="")  # fmt: skip
    run = tmp_path / "val"
    p = cli("validate-model", f"offline_dir={root / 'off'}", f"offline.data.path={csv}", "offline.data.columns.u=input",
            f"hydra.run.dir={run}", cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    got = json.loads((run / "validation.json").read_text())
    want = json.loads((root / "off" / "validation.json").read_text())
    assert got["n_samples"] == want["n_samples"] == 1001 - first_test
    assert got["free_run_nrmse"] == pytest.approx(want["free_run_nrmse"], rel=1e-9)
    assert got["one_step_nrmse"] == pytest.approx(
        want["one_step_nrmse"], rel=1e-4
    )  # train-offline keeps float32 regressors
    assert (run / "figures" / "correlation.png").is_file()


@pytest.mark.parametrize(
    "command,args,message",
    [("train-offline", ["offline.data.path={bad}"], "data.path: {bad}: row 3, column 'u': NaN"),
     ("train-offline", ["offline.data.path={tmp}/none.csv"], "data.path:"),
     ("run-online", ["experiment=buck_measured"], "data.path identifies a plant model from a measured record"),
     ("ts-analysis", ["experiment=buck_measured"], "a measured record has one period"),
     ("validate-model", ["offline_dir={tmp}"], "data.path must name the record file"),
     ("validate-model", ["offline_dir={tmp}", "offline.data.path={bad}"], "no checkpoint at"),
     ("train-offline", ["offline.data.path={short}"],
      "data: the test part has 11 rows, too few for the correlation tests"),
     ("train-offline", ["offline.data.path={short}", "offline.model.kind=network"],
      "too few for the correlation tests")],
)  # fmt: skip
def test_measured_data_mistakes_are_one_line(tmp_path, command, args, message):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,u,y\n" + "".join(f"{k * 1e-3},{'nan' if k == 2 else k % 7},{k % 5}\n" for k in range(80)))
    short = tmp_path / "short.csv"  # 60 samples: enough to read, a test part too short for the tests
    short.write_text("t,u,y\n" + "".join(f"{k * 1e-3},{(k * 7) % 11},{(k * 3) % 5}\n" for k in range(60)))
    fill = {"bad": bad, "tmp": tmp_path, "short": short}
    p = cli(command, *[a.format(**fill) for a in args], f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    out = p.stdout + p.stderr
    assert p.returncode == 2, out
    assert message.format(**fill) in out and "Traceback" not in out
