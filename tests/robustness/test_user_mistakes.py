"""Config mistakes and unreachable references: one clear line, a non-zero exit, no traceback, no work done."""

import pytest
from support import cli

RUN_ONLINE = [
    (["case.kpp=1"], "Key 'kpp' not in"),  # unknown key
    (["plant.Ts=fast"], "plant.Ts"),  # wrong type
    (["plant.Ts=-1"], "plant.Ts must be > 0"),
    (["plant.Ts=0.06", "report_dt=0.06"], "longer than a quarter of the reference period"),
    (["scenario.u_min=1", "scenario.u_max=0"], "scenario.u_min must be < scenario.u_max"),
    (["plant.L=nan"], "plant.L must be a finite number"),
    (["case=case9"], "Could not find 'case/case9'"),
    (["plant=boost"], "Could not find 'plant/boost'"),
    (["scenario=lunar"], "Could not find 'scenario/lunar'"),
    (["case=case1", "case.K2=[1.0]"], "case.K2 must have 2 values (one integral gain per rule)"),
    (["report_dt=3e-5"], "integer multiples"),
    (["scenario.u_min=0"], "the reference is out of reach"),  # the paper's sine with u in [0, 1]
    (["duration=1e6"], "GiB of trajectory"),  # sizes are estimated before allocation
    (["duration=1e5", "report_dt=1e-3"], "Shorten duration or coarsen report_dt"),
    (["plant.history_dt=1e-9"], "plant.history_dt = 1e-09 s gives"),  # would hang
    (["case=case3", "case.switch_s=true"], "case.switch_s and theorem4 exclude each other"),
    (["seed=1180591620717411303424"], "seed must be an integer in [0, 4294967295]"),  # 2**70
    (["seed=-1"], "seed must be an integer in"),  # (it said "plant.expected ...")
    (["offline.threads=0"], "threads must be an integer in [1, 1024]"),
    (["case=case3", "case.jump_hold=1e300"], "case.jump_hold must be at most 2,147,483,647 periods"),  # (C: undefined)
    (["case=case3", "case.soft_start=0.5", "duration=0.1"], "case.soft_start must be < duration"),  # (never reached r)
    (["offline.threads=1.5"], "threads"),
    (["duration=0.00015"], "duration must be a whole number of report_dt"),  # (it shortened the run silently)
    (["+case.kp=1"], "adds a key the schema does not have"),  # (it was accepted and ignored)
    (["scenario.load_step=[1.0,-4.0]"], "scenario.load_step must be"),  # (it named plant.load_step)
    (["experiment=tank", "case=pi", "scenario.load_step=[1.0,4.0]"], "plant=tank has neither"),
    (["scenario.reference.kind=file", "scenario.reference.file={tmp}/header_only.csv"], "needs at least 2"),
    (["offline.data.batch_size=0"], "data.batch_size must be >= 1"),
]
TRAIN_OFFLINE = [
    (["offline.model.rlo.rho=1.5"], "model.rlo.rho must lie in [0, 1]"),
    (["offline.model.rlo.particles=0"], "model.rlo.particles, iterations, epochs must be >= 1"),
    (["offline.model.u_lags=[-1,0]"], "model.u_lags must be distinct integers >= 0"),
    (["offline.controller.M=0"], "controller.M must be an integer >= 1 (got 0)"),
    (["offline.excitation.kind=noise"], "unknown excitation kind"),
    (["scenario.u_min=0"], "no excitation"),  # unreachable: said before any training
    (["offline.data.batch_size=0"], "data.batch_size must be >= 1"),
    (["offline.data.y_tol_frac=-1"], "data.y_tol_frac must be >= 0"),
    (["offline.model.y_lags=[1,100000]"], "model.y_lags must be a lag below half the smallest data part"),
    (["offline.data.split=[0.5,0.5]"], "data.split must have 3 values (train, validation, test)"),
]
TS_ANALYSIS = [
    (["ts_grid=[0.0,1e-4]"], "ts_grid must be a non-empty list of periods > 0"),
    (["ts_grid=[nan]"], "ts_grid must be finite numbers"),
    (["ts_grid=[]"], "ts_grid must be a non-empty list"),
    (["seed=-3"], "seed must be an integer"),
]


def check(p, message):
    out = p.stdout + p.stderr
    assert p.returncode not in (0, 130), out
    assert message in out, out
    assert "Traceback" not in out


@pytest.mark.parametrize("args,message", RUN_ONLINE)
def test_run_online_mistakes(tmp_path, args, message):
    case = [] if any(a.startswith("case=") for a in args) else ["case=pi"]
    (tmp_path / "header_only.csv").write_text("t,r\n")
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    p = cli("run-online", *case, *args, f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    check(p, message)
    assert not (tmp_path / "run" / "metrics.json").exists()


@pytest.mark.parametrize("args,message", TRAIN_OFFLINE)
def test_train_offline_mistakes(tmp_path, args, message):
    p = cli(
        "train-offline", *args, f"hydra.run.dir={tmp_path / 'run'}", f"offline.cache_dir={tmp_path / 'c'}", cwd=tmp_path
    )
    check(p, message)
    assert not list((tmp_path / "run").glob("*.pt"))


@pytest.mark.parametrize("args,message", TS_ANALYSIS)
def test_ts_analysis_mistakes(tmp_path, args, message):
    p = cli(
        "ts-analysis", *args, f"hydra.run.dir={tmp_path / 'run'}", f"offline.cache_dir={tmp_path / 'c'}", cwd=tmp_path
    )
    check(p, message)
    assert not (tmp_path / "run" / "ts_analysis.json").exists()


def test_unwritable_output_folder_is_reported_before_any_work(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    p = cli("run-online", "case=pi", f"hydra.run.dir={blocker / 'run'}", cwd=tmp_path)
    assert p.returncode == 2 and "cannot be written" in p.stderr and "Traceback" not in p.stdout + p.stderr
    p = cli("run-online", f"offline.cache_dir={blocker / 'cache'}", f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    check(p, "cannot be written")
