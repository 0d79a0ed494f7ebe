"""Shared by every test: the Agg backend, the reference simulator on the path, trained stages shared by a session."""

import os
import sys
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")
# support.py (presets, the in-process console scripts) and plant_reference.py (the independent reference
# simulator) sit beside this file
sys.path.insert(0, str(Path(__file__).parent))
os.environ.setdefault("HYDRA_FULL_ERROR", "0")
# as the console scripts set it (cli.py), before torch loads: OpenMP threads sleep between the stage's many
# small parallel regions instead of spinning, which on a machine shared by test workers costs several times
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from support import SMALL, SMALL_NETWORK, TANK_SMALL, Stages

#: the offline stages tests share, by name: each is trained once per session (and across xdist workers)
STAGES = {
    "small": SMALL,
    "small_network": [*SMALL, *SMALL_NETWORK],
    "default": [],
    "tank_small": [*TANK_SMALL, "offline.controller.retries=0"],
    #: a plant model of the shipped measured record on a small budget (no controller: a record has no plant)
    "measured_small": [
        "experiment=buck_measured",
        "offline.model.rlo.particles=2",
        "offline.model.rlo.iterations=1",
        "offline.model.rlo.final_epochs=10",
    ],
}


@pytest.fixture(scope="session")
def stages(tmp_path_factory) -> Stages:
    """`stages.run(name)`: the train-offline folder of a stage of STAGES; `stages.cache`: the cache they fill."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):  # one folder for all workers of the session
        base = base.parent
    return Stages(base / "stages", STAGES)
