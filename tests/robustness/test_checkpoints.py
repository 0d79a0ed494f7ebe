"""Checkpoints given with `offline_dir`: missing, truncated, another structure, another configuration, a pickle."""

import pickle
import shutil

import pytest
from support import SMALL, SMALL_NETWORK, cli


@pytest.fixture
def trained(stages):
    return stages.run("small")


def run_with(tmp_path, folder, *extra):
    args = [*SMALL, "duration=0.02", "log.tensorboard=false", f"offline_dir={folder}"]
    return cli("run-online", *args, f"offline.cache_dir={tmp_path / 'cache'}", *extra,
               f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)  # fmt: skip


def refused(p, message):
    out = p.stdout + p.stderr
    assert p.returncode == 2, out
    assert message in out and "Traceback" not in out, out


def test_matching_checkpoints_run(tmp_path, trained):
    p = run_with(tmp_path, trained)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "checkpoints from" in p.stdout + p.stderr and not (tmp_path / "cache").exists()


def test_missing(tmp_path, trained):
    refused(run_with(tmp_path, tmp_path / "nowhere"), "offline_dir: no such folder")


def test_truncated(tmp_path, trained):
    bad = tmp_path / "bad"
    shutil.copytree(trained, bad)
    data = (bad / "plant_model.pt").read_bytes()
    (bad / "plant_model.pt").write_bytes(data[: len(data) // 2])
    refused(run_with(tmp_path, bad), "truncated or not a checkpoint")


def test_other_structure(tmp_path, trained, stages):
    refused(run_with(tmp_path, trained, "offline.model.kind=network"), "trained with kind = polynomial, but the "
            "config asks for network")  # fmt: skip
    network = stages.run("small_network")
    refused(
        run_with(tmp_path, network, *SMALL_NETWORK, "offline.model.hidden=12"),
        "trained with hidden = 8, but the config asks for 12",
    )


def test_other_configuration(tmp_path, trained):
    refused(run_with(tmp_path, trained, "seed=1"), "made by another offline configuration")


class Evil:
    def __reduce__(self):
        return (print, ("this must never run",))


def test_code_in_a_pickle_is_refused(tmp_path, trained):
    bad = tmp_path / "evil"
    shutil.copytree(trained, bad)
    with open(bad / "plant_model.pt", "wb") as f:
        pickle.dump({"format_version": 1, "x": Evil()}, f)
    p = run_with(tmp_path, bad)
    refused(p, "plant_model.pt is truncated or not a checkpoint (not a zip archive)")
    assert "this must never run" not in p.stdout


def test_garbage_is_not_a_checkpoint(tmp_path, trained):
    bad = tmp_path / "garbage"
    shutil.copytree(trained, bad)
    (bad / "plant_model.pt").write_bytes(bytes(range(256)) * 16)
    p = run_with(tmp_path, bad)  # (it said "holds objects other than tensors" and repeated torch's advice)
    refused(p, "plant_model.pt is truncated or not a checkpoint (not a zip archive)")
    assert "weights_only" not in p.stdout + p.stderr


# -- checked whole before use (weights, metrics, partial stages) ------------------------------------------
def test_non_finite_weights_are_refused(tmp_path, trained):
    import torch

    bad = tmp_path / "nan"
    shutil.copytree(trained, bad)
    ck = torch.load(bad / "controller.pt", weights_only=True)
    next(iter(ck["state_dict"].values()))[0] = float("nan")
    torch.save(ck, bad / "controller.pt")
    refused(run_with(tmp_path, bad), "is not finite")


def test_corrupt_metrics_are_refused(tmp_path, trained):
    bad = tmp_path / "metrics"
    shutil.copytree(trained, bad)
    (bad / "metrics.json").write_text("{not json")
    refused(run_with(tmp_path, bad), "unreadable or corrupt")


@pytest.mark.parametrize(
    "text,message",
    [('{"model": 5, "controller_structure": {"b0": 1}}', "metrics.json is corrupt: model is 5, not an object"),
     ("[1, 2]", "metrics.json is corrupt: a JSON array, not an object"),  # (it said: an interrupted stage)
     ("null", "metrics.json is corrupt: a JSON null, not an object"),
     ('{"model": {"one_step_rmse": 0.1, "echo": {"zeta": 2}}, "controller_structure": {"b0": 1}}',
      "metrics.json is corrupt: model.echo is"),
     ('{"model": {"one_step_rmse": 0.1, "echo": "yes"}, "controller_structure": {"b0": 1}}',
      "metrics.json is corrupt: model.echo is"),
     (None, "metrics.json is not a file")],  # a folder (it was taken for bare checkpoints)
)  # fmt: skip
def test_metrics_of_another_shape_are_refused(tmp_path, trained, text, message):
    bad = tmp_path / "shape"
    shutil.copytree(trained, bad)
    (bad / "metrics.json").unlink()
    if text is None:
        (bad / "metrics.json").mkdir()
    else:
        (bad / "metrics.json").write_text(text)  # (the first was a traceback)
    refused(run_with(tmp_path, bad), message)


def test_an_interrupted_stage_is_refused(tmp_path, trained):
    import json

    bad = tmp_path / "partial"
    shutil.copytree(trained, bad)
    (bad / "metrics.json").write_text(json.dumps({"interrupted": True, "finished": ["plant_model"]}))
    refused(run_with(tmp_path, bad), "interrupted train-offline")


@pytest.mark.parametrize("damage", ["truncate", "file"])
def test_a_bad_cache_entry_is_moved_aside_and_retrained(tmp_path, stages, damage):
    """The next normal run repairs the cache by itself: the bad entry is kept aside, a good one trained."""
    cache = stages.cache_copy("small", tmp_path / "cache")
    (entry,) = [d for d in cache.iterdir() if d.is_dir() and not d.name.startswith(".")]
    if damage == "truncate":
        data = (entry / "plant_model.pt").read_bytes()
        (entry / "plant_model.pt").write_bytes(data[:100])
    else:
        shutil.rmtree(entry)
        entry.write_text("not a folder")
    args = [*SMALL, "duration=0.02", "log.tensorboard=false", f"offline.cache_dir={cache}"]
    p = cli("run-online", *args, f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    out = p.stdout + p.stderr
    assert p.returncode == 0 and "moved to" in out and "Traceback" not in out, out
    assert (entry / "plant_model.pt").is_file() and list(cache.glob(f"{entry.name}.bad-*"))
    again = cli("run-online", *args, f"hydra.run.dir={tmp_path / 'run2'}", cwd=tmp_path)
    assert again.returncode == 0 and "reusing" in again.stdout + again.stderr
