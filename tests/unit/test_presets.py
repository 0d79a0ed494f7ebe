"""`experiment=paper` in both commands, and a case's period reaching train-offline's stage as it reaches a run's."""

import pytest
from support import compose

from narmax_ctrl import experiment
from narmax_ctrl.config import controller_period, unused_keys
from narmax_ctrl.offline import cache


@pytest.mark.parametrize("overrides", [[], ["experiment=paper"], ["case=case3", "case.Ts=2e-4"]],
                         ids=["default", "paper", "case-period"])  # fmt: skip
def test_train_offline_trains_the_stage_run_online_uses(overrides):
    """The same hash (the cache entry run-online reads) from train-offline and from run-online's own stage."""
    t, r = compose("train_offline", *overrides), compose("run_online", *overrides)
    stage = cache.at_offline_period(t)
    assert stage.plant.Ts == controller_period(r)
    assert cache.config_hash(stage) == cache.config_hash(experiment.offline_config(r))


def test_the_paper_preset_is_the_paper_pipeline():
    """The 5-8-1 network, a black-box model of y, Case 3 as the paper prints it (P-type term, no Theorem 4)."""
    for name in ("train_offline", "run_online"):
        c = compose(name, "experiment=paper")
        assert c.offline.model.kind == "network" and c.offline.model.echo == "off"
        assert c.case.predictive == "p" and not c.case.theorem4


def test_train_offline_reads_only_the_cases_period():
    """Of a case, train-offline reads `Ts` alone: its other keys are warned about as unused, `Ts` is not."""
    unused = unused_keys(compose("train_offline", "experiment=paper"))
    assert "case.predictive" in unused and "case.alpha_X" in unused and "case.Ts" not in unused
