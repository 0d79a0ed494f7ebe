"""A hostile pass over every console script: each bad input is refused with exit code 2 and one line naming
the key (or file, row, column) and what is allowed; no traceback, no result files."""

import pytest
from test_cli import cli

RESULTS = ("metrics.json", "trajectory.npz", "validation.json", "ts_analysis.json", "export.json", "*.pt", "*.c")


def refused(p, message):
    """Exit 2, the message on exactly one error line, no traceback."""
    out = p.stdout + p.stderr
    assert p.returncode == 2, out
    assert "Traceback" not in out, out
    errors = [ln for ln in out.splitlines() if "error" in ln.lower()]
    assert len(errors) == 1 and message in errors[0], out


def no_results(folder):
    assert not [q for pattern in RESULTS for q in folder.rglob(pattern)], sorted(folder.rglob("*"))


# composition errors (Hydra's several lines and exit 1 before; `=1` was a traceback)
COMPOSITION = [
    (["plant.Ts=fast"], "plant.Ts: Value 'fast' of type 'str' could not be converted to Float"),
    (["plant=nosuch"], "Could not find 'plant/nosuch' (available: buck, tank)"),
    (["experiment=nosuch"], "Could not find 'experiment/nosuch' (available: buck_measured, tank)"),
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
    ("validate-model", ["data.Ts=fast"], "data.Ts: Value 'fast' of type 'str' could not be converted to Float"),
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
