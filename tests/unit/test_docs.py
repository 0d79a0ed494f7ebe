"""The code, configs, scripts and docs state what is true now: no history narration ("this round",
"previously", "no longer", "was 0.1 -> 0.2", ...)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: phrases that narrate a change over time rather than state what holds (case-insensitive)
HISTORY = [
    r"\b(?:this|last|earlier|previous|next|that|an?other) rounds?\b",
    r"\bpreviously\b",
    r"\bno longer\b",
    r"\bused to be\b",
    r"\b(?:we|it|they|this|that) used to\b",
    r"\bformerly\b",
    r"\buntil now\b",
    r"\banymore\b",
    r"\bas measured (?:last|before|earlier)\b",
    r"\bearlier (?:state|version|code|commit)s?\b",
    r"\bthe default since\b",
    r"\b(?:was|were|has been|have been) (?:changed|replaced|removed|renamed|raised|lowered)\b",
    r"(?<!\{)(?<!measured )(?<!apply )(?<!row 0: )(?<!\.)\bnow\b(?!:)",  # "now does X" (not "measured now")
    r"\b(?:this|next|earlier|previous|last) stop\b",
    r"\bthe stop (?:after|before)\b",
    r"\bbefore:",
    r"(?:^|[\s(])new:",
    r"\b(?:was|were|went) -?[\d.,]+(?:\s*\w+)?\s*->",
]
#: in code, configs and the README a numeric arrow ("0.00017 -> 0.00003") reads as before/after: say "against"
ARROW = r"\d\s*->\s*-?\.?\d"

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
CODE = [
    p
    for folder in ("src", "configs", "scripts", "examples")
    for p in sorted((ROOT / folder).rglob("*"))
    if p.suffix in {".py", ".yaml", ".c", ".h", ".sh", ".md"} and "egg-info" not in p.as_posix()
]


def hits(paths: list[Path], patterns: list[str]) -> list[str]:
    """`file:line: text` of every line where one of `patterns` starts (a phrase may run onto the next line)."""
    found = []
    regex = re.compile("|".join(f"(?:{p})" for p in patterns), re.IGNORECASE)
    for path in paths:
        lines = path.read_text(encoding="utf-8").splitlines()
        for n, line in enumerate(lines):
            joined = line + " " + (lines[n + 1].lstrip() if n + 1 < len(lines) else "")
            if any(m.start() < len(line) for m in regex.finditer(joined)):
                name = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
                found.append(f"{name}:{n + 1}: {line.strip()}")
    return found


def test_no_history_phrases_in_docs_code_and_configs():
    found = hits(DOCS + CODE, HISTORY)
    assert not found, "history narration (state what is true now):\n" + "\n".join(found)


def test_no_before_after_arrows_in_code_configs_and_readme():
    found = hits([ROOT / "README.md", *CODE], [ARROW])
    assert not found, "a before/after arrow (say what each setting gives):\n" + "\n".join(found)


@pytest.mark.parametrize(
    "line",
    ["as measured last round", "This round, C backend", "the default since this round", "it was previously 3",
     "The script no longer needs it", "0.00017 -> 0.00003", "the sum was 7.2 -> 1.24", "New: a flag",
     "the check now bounds it", "re-measured the stop after", "Case 3 gives 3 (before: 4)", "is no\nlonger a reader"],
)  # fmt: skip
def test_the_phrases_are_caught(tmp_path, line):
    f = tmp_path / "x.md"
    f.write_text(f"text\n{line}\n")
    assert hits([f], [*HISTORY, ARROW])


@pytest.mark.parametrize(
    "line",
    ["the previous pass's residuals", "load 6 to 4 Ohm at 1 s", "the output before the start: zero",
     "the data used to fit the model", "u -> saturate -> plant.step", "replaced by the median of its neighbours",
     "the output measured now", "`${now:%H}` names the folder", "(row 0: now)", "datetime.now()"],
)  # fmt: skip
def test_ordinary_wording_is_not_caught(tmp_path, line):
    f = tmp_path / "x.md"
    f.write_text(line)
    assert not hits([f], [*HISTORY, ARROW])
