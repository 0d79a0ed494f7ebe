import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parents[1] / "integration"))  # test_cli.cli, the subprocess helper

SMALL_OFFLINE = [  # the default (polynomial) stage on a small budget
    "excitation.n_samples=6000",
    "controller.rlo.particles=4", "controller.rlo.iterations=2", "controller.rlo.final_epochs=60",
    "controller.retries=0",
]  # fmt: skip
SMALL_NETWORK = ["model.kind=network", "model.rlo.particles=4", "model.rlo.iterations=2", "model.rlo.final_epochs=60"]
