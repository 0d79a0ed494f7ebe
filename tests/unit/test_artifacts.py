"""Whole-folder writes: the old entry survives a failed write, stale temporary folders are cleaned."""

import pytest

from narmax_ctrl import artifacts


def fill_with(text):
    def fill(tmp):
        (tmp / "a.txt").write_text(text)

    return fill


def test_replace_folder_swaps_the_whole_folder(tmp_path):
    target = tmp_path / "entry"
    artifacts.replace_folder(target, fill_with("old"))
    artifacts.replace_folder(target, fill_with("new"))
    assert (target / "a.txt").read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["entry"]  # nothing hidden left behind


def test_a_failed_write_keeps_the_old_entry(tmp_path):
    target = tmp_path / "entry"
    artifacts.replace_folder(target, fill_with("old"))

    def broken(tmp):
        (tmp / "a.txt").write_text("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        artifacts.replace_folder(target, broken)
    assert (target / "a.txt").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["entry"]


def test_stale_temporary_folders_of_a_killed_write_are_removed(tmp_path):
    target = tmp_path / "entry"
    (tmp_path / ".entry.k1ll3d").mkdir()  # a write killed before its rename
    (tmp_path / ".entry.old").mkdir()  # a kill between the two renames
    (tmp_path / ".other.tmp").mkdir()  # not ours: kept
    artifacts.replace_folder(target, fill_with("new"))
    assert sorted(p.name for p in tmp_path.iterdir()) == [".other.tmp", "entry"]


def test_json_has_null_where_a_number_is_not_finite(tmp_path):
    """A diverged free run's NRMSE (inf, nan) is written as null, and the rest as it was."""
    import json

    import numpy as np

    data = {"free_run_nrmse": float("inf"), "values": [1.5, float("nan"), np.float64(-np.inf)],
            "nested": {"ok": 2, "tuple": (float("nan"), "x")}}  # fmt: skip
    path = artifacts.write_json(tmp_path / "m.json", data)
    assert json.loads(path.read_text()) == {"free_run_nrmse": None, "values": [1.5, None, None],
                                            "nested": {"ok": 2, "tuple": [None, "x"]}}  # fmt: skip
