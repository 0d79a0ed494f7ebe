"""Overrides the schema cannot hold are refused before any work with one line naming the key: keys added with
`+` or `++`, list-valued keys of the wrong length, order or content; run-batch's sweeps are read by Hydra's own
override parser and a grid too large is refused with its count."""

import pytest
from support import cli

from narmax_ctrl import batch
from narmax_ctrl.config import ConfigError


def refused(p, message):
    """Exit 2, the message on exactly one line, no traceback."""
    out = p.stdout + p.stderr
    assert p.returncode == 2, out
    assert "Traceback" not in out, out
    assert len([ln for ln in out.splitlines() if message in ln]) == 1, out


def no_results(folder):
    made = [q for q in folder.rglob("*") if q.suffix in (".json", ".npz", ".pt", ".c")]
    assert not made, made


# (command, overrides, the message): each refused with exit 2 before anything is trained or run
REFUSED = [
    ("run-online", ["case=case3", "++case.foo=1"], "++case.foo=1 adds a key the schema does not have"),
    ("run-online", ["case=pi", "++case.alpha_X=0.2"], "++case.alpha_X=0.2 adds a key the schema does not have"),
    ("run-online", ["++scenario.reference.frequency=3"], "++scenario.reference.frequency=3 adds a key"),
    ("run-online", ["++nosuch=1"], "++nosuch=1 adds a key the schema does not have"),
    ("train-offline", ["++offline.model.poly.degrees=2"],
     "++offline.model.poly.degrees=2 adds a key the schema does not have"),
    ("validate-model", ["offline_dir=.", "offline.data.path=x.csv", "++offline.data.foo=1"],
     "++offline.data.foo=1 adds a key"),
    ("run-online", ["case=case3", "case.b0_band=[0.5]"], "case.b0_band must have 2 values (lo, hi) (got 1: [0.5])"),
    ("run-online", ["case=case3", "case.b0_band=[0.5,2,3]"], "case.b0_band must have 2 values (lo, hi) (got 3"),
    ("run-online", ["case=case3", "case.b0_band=[]"], "case.b0_band must have 2 values (lo, hi) (got 0: [])"),
    ("run-online", ["case=case3", "case.b0_band=[2,0.5]"], "case.b0_band must increase strictly (got [2.0, 0.5])"),
    ("run-online", ["case=case3", "case.b0_band=[0.5,0.5]"], "case.b0_band must increase strictly"),
    ("run-online", ["case=case3", "case.b0_band=[0.5,inf]"], "case.b0_band must be a list of finite numbers"),
    ("run-online", ["case=case1", "case.K2=[1,2,3]"], "case.K2 must have 2 values (one integral gain per rule) (got 3"),
    ("run-online", ["case=case1", "case.K1=[[1.0,2.0]]"], "case.K1 must have 2 values (a row of gains for each"),
    ("run-online", ["plant.x0=[1]"], "plant.x0 must have 2 values (i_L, v_C) (got 1: [1.0])"),
    ("run-online", ["scenario.load_step=[1,2,3]"], "scenario.load_step must have 2 values (time, value) (got 3"),
    ("run-online", ["scenario.vin_step=[1]"], "scenario.vin_step must have 2 values (time, value) (got 1"),
    ("train-offline", ["offline.data.split=[0.5,0.5]"],
     "data.split must have 3 values (train, validation, test) (got 2"),
    ("train-offline", ["offline.data.split=[0.2,0.2,0.2,0.4]"], "must have 3 values (train, validation, test) (got 4"),
    ("train-offline", ["offline.model.echo_estimate.simplex=[1,2]"], "model.echo_estimate.simplex must have 4 values"),
    ("train-offline", ["offline.model.echo_estimate.fine_simplex=[1,2,3,4,5]"], "fine_simplex must have 4 values"),
    ("run-online", ["scenario.reference.kind=table", "scenario.reference.table_t=[0,2,1]",
                    "scenario.reference.table_r=[0,1,2]"], "scenario.reference.table_t must increase strictly"),
]  # fmt: skip


@pytest.mark.parametrize("command,overrides,message", REFUSED)
def test_overrides_refused_before_any_work(tmp_path, command, overrides, message):
    run = tmp_path / "run"
    p = cli(command, *overrides,
            f"offline.cache_dir={tmp_path / 'cache'}" if command != "validate-model" else "max_lag=20",
            f"hydra.run.dir={run}", cwd=tmp_path)  # fmt: skip
    refused(p, message)
    no_results(tmp_path)
    assert not (tmp_path / "cache").exists()


def test_a_forced_override_of_an_existing_key_is_taken(tmp_path):
    """`++key=value` for a key of the schema sets it (Hydra's force-override); `--cfg job` shows the value."""
    p = cli("run-online", "case=case3", "++case.alpha_X=0.25", "--cfg", "job", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "alpha_X: 0.25" in p.stdout


# run-batch: sweeps parsed by Hydra's grammar (quoted or not, the parentheses are one value)
SWEEPS = [
    (["case.alpha_X=range(0.1,0.9,0.001)"], [801]),  # (split inside the parentheses)
    (["case.alpha_X=range(0.1,0.45,0.1)", "seed=1,2"], [4, 2]),
    (["case.alpha_X=choice(0.1,0.2,0.3)"], [3]),
    (["seed=range(3)"], [3]),
    (["seed=range(10,0,-2)"], [5]),
    (["case.b0_band=[0.4,2.5]"], [1]),  # a list is one value, not a sweep
    (["scenario.reference.file='a, b.csv'"], [1]),  # a quoted comma is part of the value
]


@pytest.mark.parametrize("overrides,sizes", SWEEPS)
def test_run_batch_sweeps_as_hydra_reads_them(overrides, sizes):
    axes = batch.axes(overrides)
    assert [len(a) for a in axes] == sizes
    key = overrides[0].split("=", 1)[0]
    assert all(o.startswith(f"{key}=") for o in axes[0])


def test_run_batch_range_values_are_hydras():
    (values,) = batch.axes(["case.alpha_X=range(0.1,0.5,0.1)"])
    assert [float(v.split("=", 1)[1]) for v in values] == pytest.approx([0.1, 0.2, 0.3, 0.4])
    (values,) = batch.axes(["seed=range(2,8,3)"])
    assert values == ["seed=2", "seed=5"]


BATCH_REFUSED = [
    (["case.alpha_X=range(0,1,1e-6)"], "the grid has 1e+06 combinations ("),  # counted, never listed
    (["case.alpha_X=range(0,1e15)"], "the grid has 1e+15 combinations"),
    (["case.alpha_X=range(0.1,0.9,0.001)", "seed=range(200)"], "the grid has 1.6e+05 combinations (801 x 200)"),
    (["case.alpha_X=range(0,1,0)"], "a range with step 0 never ends"),
    (["case.alpha_X=range(1,0)"], "the sweep has no values"),
    (["case.alpha_X=interval(0,1)"], "run-batch sweeps lists (a,b,c), choice(...) and range(...) only"),
    (["case.alpha_X=range(0.1,0.2"], "Error parsing override"),
    (["+case.foo=range(2)"], "+case.foo=range(2): adds a key the schema does not have"),
]


@pytest.mark.parametrize("overrides,message", BATCH_REFUSED)
def test_run_batch_refuses_a_sweep_it_cannot_run(overrides, message):
    with pytest.raises(ConfigError) as exc:
        batch.axes(overrides)
    assert message in str(exc.value)


@pytest.mark.parametrize("overrides,message", [
    (["'case.alpha_X=range(0.1,0.9,0.001)'", "seed=range(200)"], "the grid has 1.6e+05 combinations (801 x 200)"),
    (["++case.foo=1"], "++case.foo=1: adds a key the schema does not have"),
])  # fmt: skip
def test_run_batch_refusals_are_one_line(tmp_path, overrides, message):
    p = cli("run-batch", *[o.strip("'") for o in overrides], "--out", str(tmp_path / "b"), cwd=tmp_path)
    refused(p, message)
    assert not (tmp_path / "b").exists()
