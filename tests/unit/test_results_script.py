"""scripts/results.py: its sections, its rendering of runs on disk (fake `metrics.json` files here, no study
re-run) and a failed run, which is a cell, not a crash."""

import importlib.util
import json
import statistics
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "results.py"


@pytest.fixture(scope="module")
def results():
    spec = importlib.util.spec_from_file_location("results_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # the dataclasses look their module up
    spec.loader.exec_module(module)
    yield module
    del sys.modules[spec.name]


def finished(folder: Path, metrics: dict, code: int = 0, config: str | None = None) -> None:
    folder.mkdir(parents=True)
    (folder / "run.json").write_text(json.dumps({"code": code, "commit": "abc1234", "date": "2026-01-02",
                                                 "wall_s": 1.0}))  # fmt: skip
    if code == 0:
        (folder / "metrics.json").write_text(json.dumps(metrics))
    if config is not None:
        (folder / ".hydra").mkdir()
        (folder / ".hydra" / "config.yaml").write_text(config)


def row(text: str, label: str) -> list[str]:
    """The cells of the first table row of `text` labelled `label`."""
    line = next(ln for ln in text.splitlines() if ln.startswith(f"| {label} |"))
    return [c.strip() for c in line.strip("|").split("|")]


def test_list_names_every_section(results):
    p = subprocess.run([sys.executable, str(SCRIPT), "--list"], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    listed = [line.split()[0] for line in p.stdout.splitlines()]
    assert listed == [s.name for s in results.sections()]
    assert len(listed) == 11


def test_every_override_name_is_in_the_table(results):
    for sec in results.sections():
        for ln in sec.lines:
            assert set(ln.keys) <= set(results.OVERRIDES), (sec.name, ln.id)
            folder = Path("out") / ln.id
            args = ln.argv(ln.seeds[0], folder)
            if ln.command != "bench":
                assert f"seed={ln.seeds[0]}" in args and args[-1] == f"hydra.run.dir={folder}"


def test_a_section_renders_median_worst_knowledge_and_failures(results, tmp_path):
    sec = next(s for s in results.sections() if s.name == "mismatch")
    learning = [21.5, 40.2, 36.1, 3.25, 1234.5]
    for seed, v in enumerate(learning):
        finished(tmp_path / "mismatch" / f"default-seed{seed}", {"sum_abs_e": v,
                                                                 "max_abs_e_after_first_period": v / 100})  # fmt: skip
    for seed in range(5):  # frozen: seed 3 diverged (ranks last), the rest finite
        m = {"sum_abs_e": None if seed == 3 else 500.0 + seed, "diverged": seed == 3,
             "max_abs_e_after_first_period": 0.4}  # fmt: skip
        finished(tmp_path / "mismatch" / f"frozen-seed{seed}", m)
    finished(tmp_path / "mismatch" / "pi-seed0", {}, code=2)
    text = results.render_section(sec, results.results_of(sec, tmp_path))

    default = row(text, "**Case 3, default**")
    assert default[1] == "21.5 / 40.2 / 36.1 / 3.25 / 1,234"
    assert default[2] == f"**{statistics.median(learning)}**" == "**36.1**"
    assert default[3] == "1,234"  # the worst seed
    assert default[4] == "12.3"  # the worst max|e|: 1234.5 / 100
    assert default[5] == "none (estimated echo)"
    frozen = row(text, "the same, `case.adapt=false`")
    assert frozen[1] == "500.0 / 501.0 / 502.0 / diverged / 504.0"
    assert frozen[2:4] == ["502.0", "diverged"]
    pi = row(text, "discrete PI (`case=pi`)")
    assert pi[1] == "failed (exit 2)" and pi[2] == pi[3] == "n/a"
    assert "10 of 11 finished" in text and "abc1234 (2026-01-02)" in text


def test_the_paper_table_is_the_one_the_readme_test_reads(results, tmp_path):
    """tests/integration/test_readme.py reads the first table after this phrase, by these labels."""
    sec = next(s for s in results.sections() if s.name == "paper")
    for rid in sec.runs():
        finished(tmp_path / "paper" / rid, {"sum_abs_e": 2.0, "free_run_nrmse": 0.005})
    text = results.render_section(sec, results.results_of(sec, tmp_path))
    table = text[text.index("Paper scenario, 3 s, offline seeds 0-4") :]
    for label in ["**Case 3, default (learning on, the echo estimated from the record)**",
                  "Case 3, the plant's known delay schedule (`offline.model.echo=plant`)",
                  "black-box model (`offline.model.echo=off`), Case 3 default", "oracle feed-forward",
                  "discrete PI (`case=pi`)"]:  # fmt: skip
        assert row(table, label)[2].strip("*") == "2.00", label
    assert row(table, "the same, `case.adapt=false`")[5] == "none (estimated echo)"  # the first "the same"
    assert row(table, "oracle feed-forward")[5] == "known plant (oracle)"
    assert row(table, "black-box model (`offline.model.echo=off`), Case 3 default")[5] == "none (black-box)"
    assert row(table, "`offline.model.echo=plant`")[1:3] == [
        "0.00500 / 0.00500 / 0.00500 / 0.00500 / 0.00500",
        "0.00500",
    ]


def test_the_schedule_error_is_in_samples_against_the_plants_law(results, tmp_path):
    Ts, tau0, n = 1e-4, 0.01, 2000
    config = (
        f"plant:\n  Ts: {Ts}\n  tau0: {tau0}\n  tau_omega: 10.0\n  zeta: 0.1\n"
        f"offline:\n  excitation:\n    n_samples: {n}\n"
    )
    echo = {"found": True, "tau0": tau0 + 1.5 * Ts, "tau1": tau0, "omega": 10.0, "phi": 0.0, "zeta": 0.098,
            "estimate_s": 2.0}  # fmt: skip
    finished(tmp_path / "r", {"echo_estimate": echo, "fit_s": 8.0, "free_run_nrmse": 0.005}, config=config)
    o = results.outcome(tmp_path / "r")
    assert results.schedule_rms(o) == pytest.approx(1.5)  # a constant offset of 1.5 samples
    sec = next(s for s in results.sections() if s.name == "echo")
    finished(tmp_path / "echo" / "stage-seed0", {"echo_estimate": echo, "fit_s": 8.0, "free_run_nrmse": 0.005},
             config=config)  # fmt: skip
    text = results.render_section(sec, results.results_of(sec, tmp_path))
    assert row(text, "0")[1:8] == ["10.150 / 10.000, 10.0000, +0.0000", "10, 10, 0.1", "1.50", "0.0980", "0.00500",
                                   "2.00 / 8.00", "25 %"]  # fmt: skip
    assert row(text, "1")[1] == "not run"


def test_a_refused_run_is_recorded_as_failed_and_the_script_goes_on(results, tmp_path, monkeypatch):
    monkeypatch.setitem(results.OVERRIDES, "bad", ("no_such_key=1",))
    line = results.Line("bad", "a refused configuration", results.ESTIMATED, ("bad",), (0, 1))
    sec = results.Section("t", "t", "t", (line,), results.render_runs)
    results.run_sections([sec], jobs=2, fresh=False, out=tmp_path)  # two workers, one run each
    for seed in (0, 1):
        o = results.outcome(tmp_path / "t" / f"bad-seed{seed}")
        assert o.code == 2 and o.metrics is None  # a configuration error's exit code
        assert "no_such_key" in (tmp_path / "t" / f"bad-seed{seed}" / "console.log").read_text()
    cells = row(results.render_section(sec, results.results_of(sec, tmp_path)), "**a refused configuration**")
    assert cells[1] == "failed (exit 2) / failed (exit 2)"
