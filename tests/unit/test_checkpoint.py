"""Checkpoints: round trip under weights_only loading, and every way one can fail to fit."""

import pickle

import pytest
import torch

from narmax_ctrl import checkpoint
from narmax_ctrl.checkpoint import CheckpointError
from narmax_ctrl.models import FuzzyController, NarxPlant


@pytest.fixture
def saved(tmp_path):
    torch.manual_seed(0)
    m = NarxPlant()
    path = checkpoint.save(tmp_path / "m.pt", "plant_model", m, m.structure(), {"seed": 0}, "abc123", {"nrmse": 0.1})
    return path, m


def test_round_trip(saved):
    path, m = saved
    ck = checkpoint.load(path, "plant_model", NarxPlant().structure(), "abc123")
    assert ck["state_dict"]["hidden.weight"].dtype == torch.float64 and ck["metrics"] == {"nrmse": 0.1}
    back = checkpoint.restore(NarxPlant(), ck)
    x = torch.randn(4, 5)
    with torch.no_grad():
        assert torch.equal(back(x), m(x))
    assert not list(path.parent.glob(".*.tmp"))  # atomic write leaves no temporary file


def test_missing_and_corrupt(tmp_path, saved):
    with pytest.raises(CheckpointError, match="no checkpoint at"):
        checkpoint.load(tmp_path / "none.pt", "plant_model")
    path, _ = saved
    bad = tmp_path / "bad.pt"
    bad.write_bytes(path.read_bytes()[:200])
    with pytest.raises(CheckpointError, match="truncated or not a checkpoint"):
        checkpoint.load(bad, "plant_model")


def test_structure_kind_and_hash_mismatch(saved):
    path, _ = saved
    with pytest.raises(CheckpointError, match="hidden = 8, but the config asks for 12"):
        checkpoint.load(path, "plant_model", NarxPlant(hidden=12).structure())
    with pytest.raises(CheckpointError, match="not a 'controller'"):
        checkpoint.load(path, "controller", FuzzyController().structure())
    with pytest.raises(CheckpointError, match="another offline configuration"):
        checkpoint.load(path, "plant_model", config_hash="other")


class Evil:
    def __reduce__(self):
        return (print, ("this should never run",))


def test_a_pickle_that_runs_code_is_refused(tmp_path):
    path = tmp_path / "evil.pt"
    with open(path, "wb") as f:
        pickle.dump({"format_version": 1, "payload": Evil()}, f)
    with pytest.raises(CheckpointError, match=r"not a checkpoint \(not a zip archive\)"):  # never unpickled
        checkpoint.load(path, "plant_model")
    torch.save({"format_version": 1, "payload": Evil()}, path)  # the same in torch's zip format
    with pytest.raises(CheckpointError, match="was refused: Unsupported global: GLOBAL print") as info:
        checkpoint.load(path, "plant_model")
    assert "weights_only" not in str(info.value)  # (torch's advice to load it unsafely was repeated)


@pytest.mark.parametrize("data", [b"", b"hello\n", bytes(range(256)) * 16])
def test_a_file_that_is_not_a_zip_archive(tmp_path, data):
    path = tmp_path / "plant_model.pt"
    path.write_bytes(data)  # (random bytes: "holds objects other than tensors" and torch's weights_only advice)
    with pytest.raises(
        CheckpointError, match=r"plant_model\.pt is truncated or not a checkpoint \(not a zip archive\)"
    ):
        checkpoint.load(path, "plant_model")
