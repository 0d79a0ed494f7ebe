"""A hostile pass over every console script: each bad input is refused with exit code 2 and one line naming
the key (or file, row, column) and what is allowed; no traceback, no result files."""

import io
import json
import zipfile

import numpy as np
import pytest
from support import cli

from narmax_ctrl import report
from narmax_ctrl.records import load_records

RESULTS = ("metrics.json", "trajectory.npz", "validation.json", "ts_analysis.json", "export.json", "*.pt", "*.c")


def refused(p, message):
    """Exit 2, the message on exactly one error line, no traceback."""
    out = p.stdout + p.stderr
    assert p.returncode == 2, out
    assert "Traceback" not in out, out
    assert len([ln for ln in out.splitlines() if message in ln]) == 1, out
    assert len([ln for ln in out.splitlines() if "error" in ln.lower()]) <= 1, out


def no_results(folder):
    assert not [q for pattern in RESULTS for q in folder.rglob(pattern)], sorted(folder.rglob("*"))


# composition errors (Hydra's several lines and exit 1 before; `=1` was a traceback)
COMPOSITION = [
    (["plant.Ts=fast"], "plant.Ts: Value 'fast' of type 'str' could not be converted to Float"),
    (["plant=nosuch"], "Could not find 'plant/nosuch' (available: buck, tank)"),
    (["experiment=nosuch"], "Could not find 'experiment/nosuch' (available: buck_measured, paper, tank)"),
    (["nosuchgroup=x"], "nosuchgroup: Key 'nosuchgroup' not in"),
    (["seed=1e3"], "seed: Value '1000.0' of type 'float' could not be converted to Integer"),
    (["plant.Ts"], "Error parsing override 'plant.Ts': missing EQUAL"),
    (["=1"], "the override '=1' names no key"),
    (["hydra.run.dir=${nosuch:x}"], "Unsupported interpolation type nosuch"),
]


OTHER_COMMANDS = [
    ("train-offline", ["plant=nosuch"], "Could not find 'plant/nosuch' (available: buck, tank)"),
    ("export-c", ["export.dtype=1e3", "export.nosuch=1"], "export.nosuch: Key 'nosuch' not in"),
    ("ts-analysis", ["ts_grid=fast"], "ts_grid: Invalid value assigned: str is not a ListConfig"),
    ("validate-model", ["offline.data.Ts=fast"], "data.Ts: Value 'fast' of type 'str' could not be converted to Float"),
    ("validate-model", ["=x"], "the override '=x' names no key"),
]


@pytest.mark.parametrize("args,message", COMPOSITION)
def test_composition_errors_are_one_line(tmp_path, args, message):
    run = tmp_path / "run"
    p = cli("run-online", *args, *([] if "hydra.run.dir" in args[0] else [f"hydra.run.dir={run}"]), cwd=tmp_path)
    refused(p, message)
    assert not run.exists() and not (tmp_path / "outputs").exists()


@pytest.mark.parametrize("command,args,message", OTHER_COMMANDS)
def test_composition_errors_of_the_other_commands(tmp_path, command, args, message):
    p = cli(command, *args, f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    refused(p, message)
    assert not (tmp_path / "run").exists()


# -- compare / summarize ---------------------------------------------------------------------------------------
def fake_run(folder, metrics=None, arrays=None):
    """A finished run as compare reads it: metrics.json and trajectory.npz."""
    folder.mkdir(parents=True)
    m = {"case": "pi", "Ts": 1e-4, "duration_s": 0.01, "sum_abs_e": 1.5, "diverged": False} | (metrics or {})
    (folder / "metrics.json").write_text(json.dumps(m))
    t = np.arange(1, 101) * 1e-4
    a = {"t": t, "r": np.ones_like(t), "y": np.full_like(t, 0.9), "u": np.zeros_like(t)} | (arrays or {})
    np.savez(folder / "trajectory.npz", **a)
    return folder


# each folder is skipped with a warning that names what is wrong; the good run is still compared
COMPARE_SKIPPED = [
    ({"Ts": "fast"}, None, "metrics.json: Ts is 'fast', not a number > 0"),  # (a traceback)
    ({"Ts": None}, None, "metrics.json: Ts is None"),  # (a traceback)
    ({"case": 3}, None, "metrics.json: case is 3, not a name"),
    ({"sum_abs_e": "big"}, None, "sum_abs_e is 'big', not a number"),  # (shown as if it were a result)
    ({"sum_abs_e": True}, None, "sum_abs_e is True, not a number"),  # (ranked first, as 1)
    (None, {"t": np.array(["a"] * 100)}, "array 't' is <U1"),  # (a traceback)
    (None, {"r": np.zeros(5)}, "array 'r' is float64 of shape (5,)"),  # (a traceback)
    (None, dict.fromkeys("tryu", np.zeros((10, 10))), "array 't' is float64 of shape (10, 10)"),
    (None, dict.fromkeys("tryu", np.float64(1)), "of shape ()"),
    (None, {"u": np.ones(100) + 1j}, "array 'u' is complex128"),
]


@pytest.mark.parametrize("metrics,arrays,message", COMPARE_SKIPPED)
def test_compare_skips_a_run_that_is_not_one(tmp_path, caplog, metrics, arrays, message):
    good = fake_run(tmp_path / "good")
    bad = fake_run(tmp_path / "bad", metrics, arrays)
    assert report.main([str(bad), str(good), "--out", str(tmp_path / "cmp")]) == 0
    assert f"skipping {bad}: unreadable run (" in caplog.text and message in caplog.text
    assert (tmp_path / "cmp" / "comparison.md").read_text().count("| pi Ts=0.0001 |") == 1


def test_compare_skips_unreadable_files_of_a_run(tmp_path, caplog):
    good = fake_run(tmp_path / "good")
    text = fake_run(tmp_path / "text")
    (text / "trajectory.npz").write_text("not a zip")  # (the message suggested allow_pickle)
    binary = fake_run(tmp_path / "binary")
    (binary / ".hydra").mkdir()
    (binary / ".hydra" / "overrides.yaml").write_bytes(b"\xff\xfe\x00garbage")  # (a traceback)
    assert report.main([str(tmp_path), "--out", str(tmp_path / "cmp")]) == 0
    assert "skipping" in caplog.text and "trajectory.npz is not an .npz file" in caplog.text
    assert f"skipping {binary}: unreadable run ('utf-8' codec" in caplog.text
    assert (tmp_path / "cmp" / "comparison.md").read_text().count("| pi Ts=0.0001 |") == 1
    assert good.is_dir()


def test_compare_counts_a_run_given_twice_once(tmp_path, caplog):
    good = fake_run(tmp_path / "good")
    assert report.main([str(good), str(good / "."), str(tmp_path), "--out", str(tmp_path / "cmp")]) == 0
    assert "given twice" in caplog.text  # (it was ranked twice)
    assert (tmp_path / "cmp" / "comparison.md").read_text().count("| pi Ts=0.0001 |") == 1


COMPARE_REFUSED = [
    (["{tmp}/afile"], "afile is a file; give the run or multirun folder"),  # (it said "no finished runs")
    ([""], "an empty folder name"),  # (it compared the working directory)
    (["{tmp}/good", "--out="], "an empty folder name"),  # (it wrote into the working directory)
    (["{tmp}/good", "--out", "{tmp}/afile"], "afile cannot be written: {tmp}/afile is a file"),  # (a traceback)
    (["{tmp}/good", "--out", "{tmp}/afile/sub"], "cannot be written"),  # (a traceback)
    (["{tmp}/nosuch"], "no such folder"),
    (["{tmp}/empty"], "no finished runs"),
]


@pytest.mark.parametrize("args,message", COMPARE_REFUSED)
def test_compare_argument_mistakes(tmp_path, args, message):
    fake_run(tmp_path / "good")
    (tmp_path / "empty").mkdir()
    (tmp_path / "afile").write_text("x")
    p = cli("compare", *[a.replace("{tmp}", str(tmp_path)) for a in args], cwd=tmp_path)
    refused(p, message.replace("{tmp}", str(tmp_path)))
    assert not list(tmp_path.rglob("comparison.*"))


# -- measured records (validate-model, train-offline data.path) ----------------------------------------------------
def _csv(header="t,u,y", sep=",", cell=None, n=120):
    t = np.arange(n) * 1e-5
    u = np.sin(np.arange(n) * 0.3)
    rows = [sep.join([repr(float(a)), repr(float(b)), repr(float(b * 0.5 + 1))]) for a, b in zip(t, u, strict=True)]
    if cell is not None:
        rows[3] = cell
    return header + "\n" + "\n".join(rows) + "\n"


def _npz(path, **arrays):
    n = 120
    base = {"t": np.arange(n) * 1e-5, "u": np.sin(np.arange(n) * 0.3), "y": np.cos(np.arange(n) * 0.3)}
    np.savez(path, **{k: v for k, v in (base | arrays).items() if v is not None})


RECORDS = [  # (file, how it is written, extra overrides, message)
    ("r.csv", lambda p: p.write_text(_csv(header="t,u,u,y")), [], "names column 'u' 2 times"),  # (first one taken)
    ("r.csv", lambda p: p.write_text(_csv(sep=";", header="t;u;y")), [], "is one column: separate the columns with"),
    ("r.csv", lambda p: p.write_text(_csv(cell="3e-05,1_000,2")), [], "row 4, column 'u': not a number ('1_000')"),
    ("r.csv", lambda p: p.write_text(_csv()), ["offline.data.columns.u=y"], "column 'y' is both u and y"),  # (accepted)
    ("r.npz", lambda p: _npz(p), ["offline.data.columns.t=u"], "array 'u' is both u and t"),
    ("r.npz", lambda p: p.write_bytes(_npy(np.zeros(5))), [], "not a zip archive"),  # (a traceback: an .npy)
    ("r.npz", lambda p: p.write_text("u,y\n1,2\n"), [], "not a zip archive"),  # (it suggested allow_pickle)
    ("r.npz", lambda p: _zip(p, {"u.npy": b"raw", "y.npy": b"raw"}), [], "member 'u' is not a NumPy array"),
    ("r.npz", lambda p: _npz(p, u=np.sin(np.arange(120)) + 1j), [], "array 'u': not numeric (dtype complex128)"),
    ("r.npz", lambda p: _npz(p, u=np.array([{"a": 1}] * 120, dtype=object)), [], "Object arrays cannot be loaded"),
    ("r.csv", lambda p: p.write_text(_csv(sep=" ", header="t u y")), [], "is one column: separate the columns with"),
]


def _npy(a):
    b = io.BytesIO()
    np.save(b, a)
    return b.getvalue()


def _zip(path, members):
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)


@pytest.fixture
def model_dir(stages):
    """A train-offline folder of a plant model identified from the shipped record (the session's, read only)."""
    return stages.run("measured_small")


@pytest.mark.parametrize("name,write,extra,message", RECORDS)
def test_record_files_validate_model(tmp_path, model_dir, name, write, extra, message):
    write(tmp_path / name)
    run = tmp_path / "run"
    p = cli("validate-model", f"offline_dir={model_dir}", f"offline.data.path={tmp_path / name}", *extra,
            f"hydra.run.dir={run}", cwd=tmp_path)  # fmt: skip
    refused(p, message)
    no_results(run)


def test_a_byte_order_mark_is_not_part_of_the_header(tmp_path):
    (tmp_path / "bom.csv").write_text(_csv(), encoding="utf-8-sig")  # (it said: no time column)
    assert load_records(tmp_path / "bom.csv")[0].n_samples == 120


# -- run-batch -------------------------------------------------------------------------------------------------
TEN = ",".join(str(v) for v in range(1, 11))
BATCH = [
    (["case.alpha_X"], "'case.alpha_X': an override is key=value"),  # (it said "Error merging override case.alpha_X=")
    (["=1"], "'=1': an override is key=value"),
    (["case.alpha_X=0.1,0.2", "case.alpha_X=0.3"], "case.alpha_X is given twice"),  # (the last one won, silently)
    (["+case.foo=1,2"], "+case.foo=1,2: adds a key the schema does not have"),  # (accepted: it trained and ran)
    (["case.alpha_X=abc,0.2"], "case.alpha_X: Value 'abc' of type 'str' could not be converted to Float"),
    (["nosuchgroup=x"], "nosuchgroup: Key 'nosuchgroup' not in 'RunOnlineConfig'"),
    (["plant=nosuch"], "Could not find 'plant/nosuch' (available: buck, tank)"),
    (["hydra.run.dir=elsewhere"], "hydra.run.dir: run-batch runs in one process"),  # (ignored: the results
    # went to outputs/batch/<time> and the key was shown as a run's label)
    ([f"{k}={TEN}" for k in ("case.alpha_X", "case.alpha_Y", "case.alpha_C", "seed", "case.Ts", "duration")],
     "the grid has 1e+06 combinations (10 x 10 x 10 x 10 x 10 x 10)"),  # (expanded and composed one by one)
]  # fmt: skip


@pytest.mark.parametrize("args,message", BATCH)
def test_run_batch_mistakes(tmp_path, args, message):
    p = cli("run-batch", *args, "--out", str(tmp_path / "b"), cwd=tmp_path)
    refused(p, message)
    assert not (tmp_path / "b").exists() and not (tmp_path / "outputs").exists()


# -- values the schema types but the run cannot use --------------------------------------------------------------
VALUES = [
    ("run-online", ["case=case3", "online.backend=c", "online.c_dtype=half"], "online.c_dtype must be 'double' or"),
    (
        "train-offline",
        ["offline.cache_dir="],
        "cache_dir must be a folder (empty would write into the working directory)",
    ),
    ("run-online", ["case=case3", "offline.cache_dir= "], "cache_dir must be a folder"),
    # (an OverflowError when the delay history was allocated; 1e-12 s tried to allocate tens of GB)
    ("run-online", ["case=pi", "plant.Ts=1e-300"], "duration = 1 s at plant.Ts = 1e-300 s is 1e+300 controller steps"),
    ("run-online", ["case=pi", "plant.delay=false", "plant.Ts=1e-12"], "Shorten duration or lengthen plant.Ts"),
    ("run-online", ["case=pi", "case.Ts=1e-300"], "Shorten duration or lengthen case.Ts"),
    ("run-online", ["case=pi", "case.Ts=2e-8", "duration=1e-4"], "case.Ts (the plant's step) = 2e-08 s: the output"),
    ("run-online", ["case=pi", "plant.history_dt=1e-8"], "plant.history_dt = 1e-08 s: the output history reaches"),
    ("train-offline", ["plant.Ts=1e-300"], "plant.Ts = 1e-300 s: the output history reaches 0.18 s back"),
    ("train-offline", ["plant.Ts=1e-12"], "at most 5,000,000 are allowed (Ts >= about 3.6e-08 s)"),
    ("train-offline", ["plant=tank", "scenario=tank", "plant.Ts=1e-300"], "plant.Ts = 1e-300 s: the output history"),
    ("run-online", ["experiment=tank", "case=pi", "plant.Ts=1e-12"], "duration = 900 s at plant.Ts = 1e-12 s"),
    ("run-online", ["case=pi", "duration=0.5", "settle_s=1"], "settle_s must be < duration = 0.5 s (the metrics"),
    ("run-online", ["case=pi", "duration=0.5", "settle_s=0.5"], "settle_s must be < duration = 0.5 s"),  # (n/a)
]  # (c_dtype was refused only after training the offline stage; an empty cache_dir trained into the working folder)


@pytest.mark.parametrize("command,args,message", VALUES)
def test_values_refused_before_any_work(tmp_path, command, args, message):
    run = tmp_path / "run"
    p = cli(command, *args, f"hydra.run.dir={run}", cwd=tmp_path)
    refused(p, message)
    no_results(tmp_path)


# -- validate-model offline_dir (empty looked in the working directory; a file gave "no checkpoint at file/...") --
OFFLINE_DIR = [
    ("", "offline_dir must name a train-offline run folder, the one with plant_model.pt (empty would look in"),
    (" ", "offline_dir must name a train-offline run folder"),
    ("{tmp}/afile", "offline_dir must be a train-offline run folder, the one with plant_model.pt ({tmp}/afile is a"),
]


@pytest.mark.parametrize("value,message", OFFLINE_DIR)
def test_validate_model_offline_dir(tmp_path, value, message):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "plant_model.pt").write_text("x")  # what an empty offline_dir would have read
    p = cli("validate-model", f"offline_dir={value.replace('{tmp}', str(tmp_path))}",
            f"offline.data.path={tmp_path / 'afile'}", f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)  # fmt: skip
    refused(p, message.replace("{tmp}", str(tmp_path)))
    no_results(tmp_path / "run")


# -- scenario.reference.file (a third column was ignored silently) ------------------------------------------------
REFERENCE_FILES = [
    ("t,r,extra\n0,1,5\n1,2,6\n", "r.csv has 3 column(s); it takes exactly two, t and r"),
    ("0 1 5\n1 2 6\n", "r.csv has 3 column(s); it takes exactly two, t and r"),
    ("t\n0\n1\n", "r.csv has 1 column(s); it takes exactly two, t and r"),
    ("0;1\n1;2\n", "r.csv, line 1: the columns are separated by ';'"),  # (taken for a header: "1 data rows")
    ("t;r\n0,0;1,5\n1,0;2,5\n", "r.csv, line 1: the columns are separated by ';'"),  # (numpy's message)
    ("t,r\n0,1\n1,abc\n", "r.csv, line 3: not two numbers ('1,abc')"),  # (numpy's message, no file)
    ("t,r\n0,1\n1,nan\n", "r.csv: r must hold finite numbers only (got nan at index 1)"),
    ("\n# a comment\nt,r\n0,1\n1,2\n2,3,4\n", "r.csv has 3 column(s); it takes exactly two, t and r (line 6"),
    (b"t,r\n0,1\n1,2\n# caf\xe9\n", "r.csv is not UTF-8 text (invalid continuation byte at byte 17)"),  # (codec)
]


@pytest.mark.parametrize("text,message", REFERENCE_FILES)
def test_reference_file_columns(tmp_path, text, message):
    (tmp_path / "r.csv").write_bytes(text if isinstance(text, bytes) else text.encode())
    p = cli("run-online", "case=pi", "scenario.reference.kind=file", f"scenario.reference.file={tmp_path / 'r.csv'}",
            f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)  # fmt: skip
    refused(p, "scenario.reference: reference file " + str(tmp_path) + "/" + message)
    no_results(tmp_path / "run")


# -- the third pass: values of every kind refused before any work (each was a traceback or accepted) -----------
THIRD_PASS = [
    ("run-online", ["case=case3", "offline_dir={tmp}/afile"],
     "offline_dir must be a train-offline run folder, the one with plant_model.pt and controller.pt"),  # (no key)
    ("run-online", ["case=case3", "offline_dir={tmp}/nosuch"], "offline_dir: no such folder"),  # (no key)
    ("run-online", ["case=case3", "offline_dir="], "offline_dir must name a train-offline run folder"),  # (cache)
    ("train-offline", ["offline.excitation.kind=aprbs", "offline.excitation.hold_min=0",
                       "offline.excitation.hold_max=1000000000000"],
     "excitation.hold_min must be in [1, offline.excitation.hold_max"),
    ("train-offline", ["offline.excitation.block=-1"], "excitation.block must be > 0 (x time scale) (got -1.0)"),
    ("train-offline", ["offline.excitation.margin=-1"], "excitation.margin must be >= 0"),  # (named lo, hi)
    ("train-offline", ["offline.excitation.kind=multisine", "offline.excitation.n_freqs=1000000000000"],
     "excitation.n_freqs must be in [1, offline.excitation.n_samples / 2"),  # (tried to allocate it)
    ("train-offline", ["offline.excitation.kind=chirp", "offline.excitation.f_max=1e9"],
     "excitation.f_max must be below the Nyquist"),
    ("train-offline", ["offline.excitation.slow_hold_min_s=0.5", "offline.excitation.slow_hold_max_s=0.1"],
     "excitation.slow_hold_max_s must be >= offline.excitation.slow_hold_min_s"),
    ("train-offline", ["offline.excitation.kind=nosuch"], "excitation.kind: unknown excitation kind 'nosuch'; allowed"),
    ("train-offline", ["offline.cache_dir={tmp}/afile"], "cache_dir: folder"),  # (a traceback while checking)
    ("run-online", ["case=pi", "scenario.reference.omega=0"], "scenario.reference.omega must be > 0"),  # (a constant)
    ("run-online", ["case=pi", "scenario.reference.kind=step", "scenario.reference.step_time=-1"],
     "scenario.reference.step_time must be >= 0"),  # (accepted)
    ("run-online", ["case=pi", "scenario.reference.kind=file"], "scenario.reference.file must be a CSV file"),
    ("run-online", ["case=pi", "scenario.reference.file=/tmp/ü.csv"],
     "the character 'ü' is not allowed unquoted; quote a value"),  # (LexerNoViableAltException)
    ("run-online", ["case=pi", "scenario.reference.file=a)b"], "Error parsing override 'scenario.reference.file=a)b'"),
    ("ts-analysis", ["ts_grid=[1e-4,1e-4]"], "ts_grid names 0.0001 s more than once"),  # (studied twice)
    ("ts-analysis", ["excitation_s=1e300"], "ts_grid: excitation_s = 1e+300 s at Ts = 2e-05 s is 5e+304 samples"),
    ("ts-analysis", ["ts_grid=[1e3]"], "ts_grid: the period 1000 s: plant.history_dt"),  # (after the other periods)
    ("export-c", ["export.out_dir="], "export.out_dir must be a folder, or null for the run folder"),  # (run folder)
    ("export-c", ["export.out_dir={tmp}/afile"], "export.out_dir: folder {tmp}/afile cannot be written"),
    ("train-offline", ["offline.model.kind=polynomial", "offline.model.poly.max_zero=0"],
     "model.poly.max_zero must be a number > 0 or null (got 0.0)"),  # (no term would ever be admitted)
    ("run-online", ["offline.controller.retries=-1"], "controller.retries must be >= 0 (got -1)"),  # (trained none)
    ("train-offline", ["offline.model.kind=auto"], "model.kind must be one of ('polynomial', 'network') (got 'auto')"),
    ("train-offline", ["offline.model.poly.noise_lags=[]", "offline.model.poly.noise_u_lags=[0]"],
     "model.poly.noise_u_lags = [0] needs noise terms: offline.model.poly.noise_lags is empty"),  # (no term)
    ("train-offline", ["offline.model.poly.noise_u_lags=[4]"],
     "noise_u_lags must be distinct input lags in 0..offline.model.poly.max_u_lag = 3 (got [4])"),  # (KeyError)
    ("train-offline", ["offline.model.poly.noise_passes=-1"],
     "model.poly.noise_passes must be an integer >= 0 (got -1)"),
    ("train-offline", ["offline.model.poly.output_error_evaluations=0"],
     "model.poly.output_error_evaluations must be an integer >= 1 (got 0)"),
    ("train-offline", ["offline.controller.fallback=pairs"],
     "controller.fallback must be one of ('direct', 'specialized') or null (got 'pairs')"),  # (never used)
    ("train-offline", ["experiment=buck_measured", "offline.data.despike=0"],
     "data.despike must be > 0 (output units) or null (got 0.0)"),  # (every one-sample wiggle replaced)
    ("train-offline", ["experiment=buck_measured", "offline.data.despike=inf"], "data.despike must be a finite number"),
]  # fmt: skip


@pytest.mark.parametrize("command,args,message", THIRD_PASS)
def test_third_pass_refused_before_any_work(tmp_path, command, args, message):
    (tmp_path / "afile").write_text("x")
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    p = cli(command, *args, f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    refused(p, message.replace("{tmp}", str(tmp_path)))
    no_results(tmp_path)
    assert not (tmp_path / "outputs").exists()  # the default cache_dir: nothing trained


def test_a_hold_longer_than_the_record_is_cut(tmp_path):
    from narmax_ctrl import excitation

    u = excitation.aprbs(np.random.default_rng(0), 100, 0.0, 1.0, 1, 10**12)  # (tried to allocate terabytes)
    assert u.shape == (100,) and np.all(u == u[0])


def test_a_multisine_is_evaluated_in_parts(monkeypatch):
    from narmax_ctrl import excitation

    whole = excitation.multisine(np.random.default_rng(0), 500, 1e-4, 1.0, 1000.0, 30, -1.0, 1.0)
    monkeypatch.setattr(excitation, "MULTISINE_CHUNK", 70)  # a few rows at a time: the same numbers
    assert np.array_equal(excitation.multisine(np.random.default_rng(0), 500, 1e-4, 1.0, 1000.0, 30, -1.0, 1.0), whole)


# -- keys the command does not read: a warning names each (a sweep may vary a key only some jobs read) ----------
UNUSED = [  # (config, overrides, the keys warned about)
    ("run_online", ["case=pi", "offline_dir=/x", "offline.model.hidden=3", "offline.excitation.n_samples=500"],
     ["offline_dir", "offline.model.hidden", "offline.excitation.n_samples"]),
    ("run_online", ["case=pi", "scenario.reference.file=r.csv", "online.c_dtype=float"],
     ["scenario.reference.file", "online.c_dtype"]),
    ("run_online", ["case=case3", "offline.excitation.hold_min=3", "offline.model.hidden=3", "offline.cache_dir=c"],
     ["offline.excitation.hold_min", "offline.model.hidden"]),  # the default plant model is the polynomial
    ("run_online", ["case=case3", "offline.model.kind=network", "offline.model.poly.degree=1"],
     ["offline.model.poly.degree"]),
    ("train_offline", ["offline.data.path=r.csv", "offline.excitation.kind=white", "offline.controller.M=3",
                       "offline.cache_dir=c"],
     ["offline.excitation.kind", "offline.controller.M", "offline.cache_dir"]),
    ("train_offline", ["offline.data.columns.u=x", "offline.model.kind=polynomial", "offline.model.hidden=3",
                       "offline.model.poly.degree=1"],
     ["offline.data.columns.u", "offline.model.hidden"]),
    ("ts_analysis", ["offline.excitation.n_samples=500", "offline.controller.p=1", "plant.Ts=1e-5",
                     "offline.model.u_lags=[0]"],
     ["offline.excitation.n_samples", "offline.controller.p", "plant.Ts", "offline.model.u_lags"]),
    ("export_c", ["duration=2", "log.figures=false", "online.backend=c", "case.alpha_X=0.2"],
     ["duration", "log.figures", "online.backend"]),
    ("validate_model", ["offline_dir=x", "offline.data.split=[0.5,0.25,0.25]", "max_lag=5"],
     ["offline.data.split"]),
    ("train_offline", ["offline.data.path=r.csv", "offline.model.poly.max_zero=0.3"],
     ["offline.model.poly.max_zero"]),  # no controller
    ("ts_analysis", ["offline.model.poly.max_zero=0.3"], ["offline.model.poly.max_zero"]),
]  # fmt: skip


@pytest.mark.parametrize("name,overrides,keys", UNUSED)
def test_unused_keys_are_named(name, overrides, keys):
    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    import narmax_ctrl.cli  # noqa: F401  registers the schemas
    from narmax_ctrl.config import given_unused, unused_keys

    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfg = OmegaConf.to_object(compose(name, overrides=overrides))
    assert [k for k, _ in given_unused(overrides, unused_keys(cfg))] == keys


def test_unused_keys_and_a_default_settle_time_are_warned(tmp_path):
    run = tmp_path / "run"
    p = cli("run-online", "case=pi", "duration=0.05", "log.tensorboard=false", "log.figures=false",
            "offline_dir=nosuch", "scenario.reference.step_final=3", f"hydra.run.dir={run}", cwd=tmp_path)  # fmt: skip
    out = p.stdout + p.stderr
    assert p.returncode == 0 and "Traceback" not in out, out
    lines = [ln for ln in out.splitlines() if "WARNING" in ln]
    assert len(lines) == 3, out
    assert "offline_dir is not used by run-online here (case=pi has no offline stage" in lines[0]
    assert "scenario.reference.step_final is not used by run-online here (scenario.reference.kind=sine" in lines[1]
    # (the metrics said n/a without a word: the default settle time is the reference's period, 0.209 s)
    assert "settle_s is null, which skips the reference period (0.2094 s), but duration = 0.05 s" in lines[2]
    assert json.loads((run / "metrics.json").read_text())["rms_e"] is None
