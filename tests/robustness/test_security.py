"""Nothing unpickles without weights_only; nothing evaluates configuration values as code."""

import re
from pathlib import Path

SRC = Path(__file__).parents[2] / "src" / "narmax_ctrl"


def sources():
    return {p: p.read_text() for p in SRC.rglob("*.py")}


def test_every_torch_load_is_weights_only():
    calls = [(p, m) for p, text in sources().items() for m in re.finditer(r"torch\.load\((.*)\)", text)]
    assert calls, "the checkpoint loader is expected to call torch.load"
    assert all("weights_only=True" in m.group(1) for _, m in calls), calls
    assert not any("pickle.load" in text or ("np.load(" in text and "allow_pickle=True" in text)
                   for text in sources().values())  # fmt: skip


def test_no_eval_or_exec_on_configuration():
    pattern = re.compile(r"(?<![\w.])(eval|exec)\(")
    offenders = [str(p) for p, text in sources().items() if pattern.search(text)]
    assert offenders == []
