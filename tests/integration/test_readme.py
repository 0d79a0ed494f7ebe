"""The README's numbers are what the commands beside them print: the main job's summary line and the
`sum|e|` of each `run-online` line of "The main job", run on the session's default offline stage; its
headline table (minutes to reproduce) quotes docs/results.md's first table."""

import re
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

import narmax_ctrl.cli  # noqa: F401  registers the schemas
from narmax_ctrl.experiment import run_online

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text(encoding="utf-8")
RESULTS = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
#: the summary line `run-online` prints, as the README quotes it
SUMMARY = re.compile(r"case3: sum\|e\| = ([\d.]+), rms e = ([\d.e+-]+), max\|e\| = ([\d.e+-]+)")
#: a command line with its figure: `run-online <overrides>   # ...: sum|e| <number>`
LINE = re.compile(r"^run-online((?: [\w.=,-]+)*)\s+#.*sum\|e\| ([\d,.]+)\s*$", re.M)
#: the offline stage's float32 training may differ in the last digits between machines and thread counts
REL = 2e-3


def printed(text: str) -> tuple[float, float]:
    """A number as the README prints it, and half a unit of its last digit."""
    digits = text.replace(",", "")
    decimals = len(digits.partition(".")[2].partition("e")[0])
    exponent = int(digits.partition("e")[2] or 0)
    return float(digits), 0.5 * 10.0 ** (exponent - decimals)


def agrees(measured: float, text: str) -> bool:
    value, half_unit = printed(text)
    return abs(measured - value) <= max(half_unit, REL * abs(value))


def run(tmp_path: Path, cache: Path, *overrides: str) -> dict:
    ov = [f"offline.cache_dir={cache}", "log.tensorboard=false", *overrides]
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfg = OmegaConf.to_object(compose("run_online", overrides=ov))
    return run_online(cfg, tmp_path / "_".join(overrides or ("default",)))


def test_the_reader_finds_the_readme_numbers():
    assert SUMMARY.search(README), "the main job's summary line is not in the README"
    lines = LINE.findall(README)
    assert len(lines) >= 4, lines
    assert printed("0.853111") == (0.853111, pytest.approx(5e-7))
    assert printed("2,042") == (2042.0, 0.5)
    assert printed("8.46e-05") == (8.46e-05, pytest.approx(5e-8))
    assert not agrees(0.86, "0.853111") and agrees(0.8531112, "0.853111")


@pytest.mark.slow
def test_the_readme_numbers_are_what_the_commands_print(tmp_path, stages):
    stages.run("default")
    m = run(tmp_path, stages.cache)
    s, rms, mx = SUMMARY.search(README).groups()
    assert agrees(m["sum_abs_e"], s), (m["sum_abs_e"], s)
    assert agrees(m["rms_e"], rms), (m["rms_e"], rms)
    assert agrees(m["max_abs_e_after_first_period"], mx), (m["max_abs_e_after_first_period"], mx)
    wrong = []
    for args, figure in LINE.findall(README):
        got = run(tmp_path, stages.cache, *args.split())["sum_abs_e"]
        if got is None or not agrees(got, figure):
            wrong.append(f"run-online{args}: README {figure}, the command {got}")
    assert not wrong, "\n".join(wrong)


def first_table(text: str) -> list[list[str]]:
    """The cells of the first Markdown table in `text` (header and rule rows left out)."""
    rows, started = [], False
    for line in text.splitlines():
        if line.startswith("|"):
            started = True
            cells = [c.strip() for c in line.strip("|").split("|")]
            if not set("".join(cells)) <= set("-: "):
                rows.append(cells)
        elif started:
            break
    return rows[1:]


def test_the_headline_figures_are_the_medians_of_the_results_table():
    """Each headline median in the README is the median of its line in docs/results.md (where it was measured)."""
    headline = {row[0]: row[-1] for row in first_table(README)}
    results = first_table(RESULTS[RESULTS.index("Paper scenario, 3 s, offline seeds 0-4") :])
    # a line's label, and for "the same, ..." the line it varies; the oracle and the PI: one figure, no median
    labels = [row[0] if not row[0].startswith("the same") else f"{results[i - 1][0]} / {row[0]}"
              for i, row in enumerate(results)]  # fmt: skip
    medians = {label: (row[2] or row[1]) for label, row in zip(labels, results, strict=True)}
    default = "**Case 3, default (learning on, the echo estimated from the record)**"
    pairs = {
        "Case 3, default": default,
        "Case 3, `offline.model.echo=plant`": "Case 3, the plant's known delay schedule (`offline.model.echo=plant`)",
        "Case 3, `offline.model.echo=off`": "black-box model (`offline.model.echo=off`), Case 3 default",
        "the default, learning frozen (`case.adapt=false`)": f"{default} / the same, `case.adapt=false`",
        "oracle feed-forward (`case=oracle`)": "oracle feed-forward",
        "discrete PI (`case=pi`)": "discrete PI (`case=pi`)",
    }
    assert set(headline) == set(pairs), set(headline) ^ set(pairs)
    for ours, theirs in pairs.items():
        assert headline[ours] == medians[theirs].strip("*"), (ours, headline[ours], medians[theirs])
