"""`compare` over a small multirun: the table matches the jobs' metrics, stopped runs rank last."""

import json

from support import cli

from narmax_ctrl.report import main


def test_compare_on_a_small_multirun(tmp_path):
    sweep = tmp_path / "sweep"
    p = cli("run-online", "-m", "case=pi,oracle,case1", "duration=0.25", "log.tensorboard=false",
            "y_bound=30", f"hydra.sweep.dir={sweep}", cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    out = tmp_path / "report"
    assert main([str(sweep), "--out", str(out)]) == 0
    md = (out / "comparison.md").read_text().splitlines()
    rows = [ln.split(" | ") for ln in md[2:]]
    assert [r[2] for r in rows] == ["oracle", "pi", "case1"]  # case1 at 1e-4 diverges past 30 V: last
    metrics = {json.loads(f.read_text())["case"]: json.loads(f.read_text()) for f in sweep.glob("*/metrics.json")}
    assert metrics["case1"]["diverged"] and metrics["case1"]["sum_abs_e"] is None
    assert rows[0][6] == f"{metrics['oracle']['sum_abs_e']:.4g}"
    assert (out / "fig5_comparison.png").stat().st_size > 20_000 and (out / "comparison.csv").is_file()

    # a corrupt run is skipped with a warning; a NaN sum ranks with the diverged runs, not first
    by_case = {json.loads(f.read_text())["case"]: f for f in sweep.glob("*/metrics.json")}
    by_case["case1"].write_text("{truncated")
    m = json.loads(by_case["oracle"].read_text())
    by_case["oracle"].write_text(json.dumps(m | {"sum_abs_e": float("nan")}))
    assert main([str(sweep), "--out", str(tmp_path / "again")]) == 0
    rows = [ln.split(" | ") for ln in (tmp_path / "again" / "comparison.md").read_text().splitlines()[2:]]
    assert [r[2] for r in rows] == ["pi", "oracle"]


def test_compare_says_when_there_is_nothing(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
