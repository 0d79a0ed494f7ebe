"""One validator per key (`config.rules.owns`): no key has two owners, a validator that checks a key it does not
own fails, and every command's shipped configurations pass their checks under that rule."""

import pytest
from support import compose

from narmax_ctrl.config import rules, validate
from narmax_ctrl.config.rules import OWNERS, owns, require

#: configurations that between them run every validator (each command; a measured record; every excitation kind;
#: the network; Case 3 from a folder; a case without an offline stage)
CONFIGS = [
    ("run_online", []),
    ("run_online", ["case=pi"]),
    ("run_online", ["experiment=paper"]),
    ("run_online", ["experiment=tank"]),
    ("run_online", ["offline_dir=."]),
    ("train_offline", []),
    ("train_offline", ["experiment=buck_measured"]),
    ("train_offline", ["case=case1"]),
    ("export_c", []),
    ("ts_analysis", []),
    ("validate_model", ["offline_dir=.", "experiment=buck_measured"]),
    *[("train_offline", [f"offline.excitation.kind={k}"]) for k in ("aprbs", "white", "multisine", "chirp")],
]


def test_no_key_has_two_owners():
    clashes = [(a, b) for a in OWNERS for b in OWNERS if a != b and (b == a or b.startswith(a + "."))]
    assert not clashes, clashes


def test_a_second_owner_of_a_key_is_refused_when_it_registers():
    key = next(iter(OWNERS))
    with pytest.raises(RuntimeError, match="one validator per key"):
        owns(f"{key}.deeper")(lambda: None)
    assert f"{key}.deeper" not in OWNERS


def test_a_validator_that_checks_a_key_it_does_not_own_fails(monkeypatch):
    monkeypatch.setattr(rules, "OWNERS", dict(OWNERS))  # the toy validator's registration goes away with the test

    @owns("toy.key")
    def toy() -> None:
        require(True, "toy.key", "anything", 1)  # its own: fine
        require(True, "seed", "anything", 1)  # the seed's validator owns it

    with pytest.raises(AssertionError, match="checks seed, which .*_check_seed owns"):
        toy()


@pytest.mark.parametrize(("name", "overrides"), CONFIGS, ids=[f"{n} {' '.join(o)}" for n, o in CONFIGS])
def test_every_shipped_configuration_passes_under_one_validator_per_key(name, overrides, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # offline_dir=. is a folder; the cache folder is created nowhere
    validate(compose(name, *overrides, f"offline.cache_dir={tmp_path / 'cache'}"))


def test_the_offline_nodes_keys_are_named_in_full():
    with pytest.raises(Exception, match=r"^offline\.model\.poly\.degree must be 1, 2 or 3 \(got 4\)$"):
        validate(compose("train_offline", "offline.model.poly.degree=4"))
