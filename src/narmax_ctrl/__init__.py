"""narmax-ctrl: two-stage neural-fuzzy predictive control of sampled nonlinear plants.

The Python API, without Hydra (a notebook's view of the pipeline)::

    import narmax_ctrl as nc

    plant = nc.BuckConverter(1e-4)                          # or your own nc.Plant subclass
    reference = nc.Sine(amplitude=12.0, omega=30.0)
    offline = nc.train_offline(plant, reference, nc.OfflineSettings(u_bounds=(-1.0, 1.0)), "outputs/nb")
    controller = nc.AdaptivePredictive.from_offline(offline, nc.Case3Settings(), u_bounds=(-1.0, 1.0))
    traj = nc.run_closed_loop(nc.BuckConverter(1e-4), controller, reference, duration=1.0, u_bounds=(-1.0, 1.0))
    print(nc.tracking_metrics(traj, settle_s=reference.period, u_min=-1.0, u_max=1.0)["sum_abs_e"])

    model = nc.identify(u, y, Ts)                            # a plant model from measured arrays
    print(model.describe(), model.validate(u_new, y_new)["free_run_nrmse"])
    traj = nc.run_closed_loop(model.as_plant(), nc.DiscretePI(Ts), nc.Step(final=1.0), duration=1.0)

Every constructor and function checks its arguments first: a `TypeError` or `ValueError` naming the argument.
"""

from typing import TYPE_CHECKING

from ._lazy import exports
from ._version import __version__

#: the public names and the submodule each comes from ("module:attribute" where it is named otherwise there);
#: imported on first use, so `import narmax_ctrl` (and the configuration check of a console command) stays light
_EXPORTS = {
    "AdaptivePredictive": "online",
    "BuckConverter": "plants",
    "Case3Settings": "online",
    "ConfigError": "config",
    "Controller": "controllers",
    "DiscretePI": "controllers",
    "FuzzyController": "models",
    "HeatedTank": "plants",
    "IdentifiedModel": "identified",
    "NarxPlant": "models",
    "Observation": "controllers",
    "OfflineResult": "offline",
    "OfflineSettings": "offline",
    "Plant": "plants",
    "PolyNarx": "models",
    "QuasiStaticInverse": "controllers",
    "Reference": "signals",
    "SimResult": "plants",
    "Sine": "signals",
    "SingleNeuron": "controllers",
    "Step": "signals",
    "TSFuzzyIntegral": "controllers",
    "Tabulated": "signals",
    "TimeGrid": "closed_loop",
    "Trajectory": "closed_loop",
    "identify": "identified",
    "run_closed_loop": "closed_loop:simulate",
    "tracking_metrics": "metrics",
    "train_offline": "offline:train",
}

__getattr__, __dir__ = exports(__name__, _EXPORTS)

if TYPE_CHECKING:
    from .closed_loop import TimeGrid, Trajectory
    from .closed_loop import simulate as run_closed_loop
    from .config import ConfigError
    from .controllers import Controller, DiscretePI, Observation, QuasiStaticInverse, SingleNeuron, TSFuzzyIntegral
    from .identified import IdentifiedModel, identify
    from .metrics import tracking_metrics
    from .models import FuzzyController, NarxPlant, PolyNarx
    from .offline import OfflineResult, OfflineSettings
    from .offline import train as train_offline
    from .online import AdaptivePredictive, Case3Settings
    from .plants import BuckConverter, HeatedTank, Plant, SimResult
    from .signals import Reference, Sine, Step, Tabulated

__all__ = [
    "AdaptivePredictive",
    "BuckConverter",
    "Case3Settings",
    "ConfigError",
    "Controller",
    "DiscretePI",
    "FuzzyController",
    "HeatedTank",
    "IdentifiedModel",
    "NarxPlant",
    "Observation",
    "OfflineResult",
    "OfflineSettings",
    "Plant",
    "PolyNarx",
    "QuasiStaticInverse",
    "Reference",
    "SimResult",
    "Sine",
    "SingleNeuron",
    "Step",
    "TSFuzzyIntegral",
    "Tabulated",
    "TimeGrid",
    "Trajectory",
    "__version__",
    "identify",
    "run_closed_loop",
    "tracking_metrics",
    "train_offline",
]
