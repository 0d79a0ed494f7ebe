"""validate-model compares the record's period with the model's, always; a file or folder the OS will not let
the tool read or write is reported as that (permission denied, naming it), not as a bad file."""

import os
import stat

import numpy as np
import pytest
from support import cli

from narmax_ctrl import artifacts, assess, checkpoint
from narmax_ctrl.records import RecordError, dataset_path, load_records


def refused(p, message):
    """Exit 2, the message on exactly one line, no traceback."""
    out = p.stdout + p.stderr
    assert p.returncode == 2, out
    assert "Traceback" not in out, out
    assert len([ln for ln in out.splitlines() if message in ln]) == 1, out


@pytest.fixture
def model_dir(stages):
    """A train-offline folder of a plant model identified from the shipped record (the session's, read only)."""
    return stages.run("measured_small")


def shipped_at(path, factor):
    """The shipped record with its time column stretched by `factor` (the same samples at another period)."""
    (rec,) = load_records(dataset_path("buck_id.csv"), {"u": "input", "y": "y", "t": "sampling_time"})
    t = np.arange(rec.n_samples) * rec.Ts * factor
    rows = "\n".join(f"{a!r},{b!r},{c!r}" for a, b, c in zip(t.tolist(), rec.u.tolist(), rec.y.tolist(), strict=True))
    path.write_text("t,u,y\n" + rows + "\n")
    return path


def test_the_checkpoint_knows_its_period(model_dir):
    ck = checkpoint.load(model_dir / "plant_model.pt", "plant_model")
    assert assess.model_period(ck) == pytest.approx(1e-5)  # the shipped record's time column


@pytest.mark.parametrize("factor", [2.0, 0.5, 1.01])  # (accepted: a fit of -365 %)
def test_validate_model_refuses_a_record_at_another_period(tmp_path, model_dir, factor):
    rec = shipped_at(tmp_path / "r.csv", factor)
    p = cli("validate-model", f"offline_dir={model_dir}", f"offline.data.path={rec}", f"hydra.run.dir={tmp_path / 'v'}",
            cwd=tmp_path)  # fmt: skip
    refused(p, f"is sampled at {1e-5 * factor:g} s, the model of")
    assert "at 1e-05 s" in p.stdout + p.stderr
    assert not (tmp_path / "v" / "validation.json").exists()


def test_validate_model_takes_a_record_at_its_period(tmp_path, model_dir):
    rec = shipped_at(tmp_path / "r.csv", 1.0 + 1e-6)  # within the records' tolerance of the period
    p = cli("validate-model", f"offline_dir={model_dir}", f"offline.data.path={rec}", f"hydra.run.dir={tmp_path / 'v'}",
            cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    assert (tmp_path / "v" / "validation.json").is_file()


# -- permissions: chmod blocks nothing for root, so those tests skip there; the OS error itself is simulated too
def _blocked(path) -> bool:
    """chmod 000 on `path` stops this process reading it (not as root)."""
    if os.geteuid() == 0:
        return False
    try:
        with open(path, "rb"):
            return False
    except PermissionError:
        return True


@pytest.fixture
def unreadable(tmp_path):
    """`make(path)`: `path` set to mode 000 (restored afterwards); skips where that does not block reading."""
    made = []

    def make(path):
        path.chmod(0)
        made.append(path)
        if not _blocked(path if path.is_file() else path / "x"):
            pytest.skip("chmod does not block reading here (root)")
        return path

    yield make
    for p in made:
        p.chmod(stat.S_IRWXU)


def test_an_unreadable_checkpoint_is_permission_denied(tmp_path, model_dir, unreadable):
    folder = tmp_path / "off"
    folder.mkdir()
    (folder / "plant_model.pt").write_bytes((model_dir / "plant_model.pt").read_bytes())
    unreadable(folder / "plant_model.pt")
    p = cli("validate-model", f"offline_dir={folder}", f"offline.data.path={dataset_path('buck_id.csv')}",
            "offline.data.columns.u=input", "offline.data.columns.t=sampling_time", f"hydra.run.dir={tmp_path / 'v'}",
            cwd=tmp_path)  # fmt: skip
    refused(p, "plant_model.pt cannot be read: Permission denied")
    assert "truncated" not in p.stdout + p.stderr


def test_an_unreadable_record_is_permission_denied(tmp_path, unreadable):
    rec = shipped_at(tmp_path / "r.csv", 1.0)
    unreadable(rec)
    with pytest.raises(RecordError, match=r"r\.csv: cannot be read \(Permission denied\)"):
        load_records(rec)


# the OS's refusal, simulated where chmod cannot produce it (as root): what each reader reports
def _deny(monkeypatch, name):
    real = open

    def fake(path, *args, **kwargs):
        if str(path).endswith(name):
            raise PermissionError(13, "Permission denied", str(path))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(artifacts, "open", fake, raising=False)


def test_a_denied_checkpoint_is_reported_as_denied(tmp_path, model_dir, monkeypatch):
    _deny(monkeypatch, "plant_model.pt")
    with pytest.raises(checkpoint.CheckpointError, match="plant_model.pt cannot be read: Permission denied"):
        checkpoint.load(model_dir / "plant_model.pt", "plant_model")


@pytest.mark.parametrize("suffix", [".csv", ".npz"])  # (an .npz: "not a zip archive")
def test_a_denied_record_is_reported_as_denied(tmp_path, monkeypatch, suffix):
    rec = tmp_path / f"r{suffix}"
    np.savez(rec, u=np.arange(100.0) % 7, y=np.arange(100.0) % 5) if suffix == ".npz" else rec.write_text("u,y\n")
    _deny(monkeypatch, rec.name)
    with pytest.raises(RecordError, match=rf"r\{suffix}: cannot be read \(Permission denied\)"):
        load_records(rec, Ts=1e-4)


def test_a_denied_reference_file_is_one_line(tmp_path, monkeypatch):
    (tmp_path / "ref.csv").write_text("t,r\n0,1\n1,2\n")
    _deny(monkeypatch, "ref.csv")
    p = cli("run-online", "case=pi", "scenario.reference.kind=file", f"scenario.reference.file={tmp_path / 'ref.csv'}",
            f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)  # fmt: skip
    refused(p, "ref.csv cannot be read (Permission denied)")


def test_an_offline_dir_below_an_unreadable_folder_is_permission_denied(tmp_path, unreadable):
    (tmp_path / "locked" / "off").mkdir(parents=True)
    unreadable(tmp_path / "locked")
    p = cli("validate-model", f"offline_dir={tmp_path / 'locked' / 'off'}", f"offline.data.path={tmp_path / 'r.csv'}",
            f"hydra.run.dir={tmp_path / 'v'}", cwd=tmp_path)  # fmt: skip
    refused(p, "cannot be read (Permission denied)")
    assert "no such folder" not in p.stdout + p.stderr
