"""What the offline stage is told: the parts of the configuration it uses, with the run's input bounds."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from .. import arguments as arg
from ..config import ControllerCfg, DataCfg, ExcitationCfg, ModelCfg


@dataclass(frozen=True)
class OfflineSettings:
    u_bounds: tuple[float, float] = (-1.0, 1.0)  # the scenario's input bounds
    excitation: ExcitationCfg = field(default_factory=ExcitationCfg)
    data: DataCfg = field(default_factory=DataCfg)
    model: ModelCfg = field(default_factory=ModelCfg)
    controller: ControllerCfg = field(default_factory=ControllerCfg)
    seed: int = 0
    threads: int = 2  # torch threads of the training (TrainOfflineConfig.threads)
    progress: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "u_bounds", arg.bounds(self.u_bounds, "u_bounds"))
        for name, cls in (("excitation", ExcitationCfg), ("data", DataCfg), ("model", ModelCfg),
                          ("controller", ControllerCfg)):  # fmt: skip
            arg.instance(getattr(self, name), name, cls, f"a {cls.__name__} (narmax_ctrl.config)")
        arg.seed(self.seed)
        arg.integer(self.threads, "threads", 1, arg.MAX_THREADS)
        arg.flag(self.progress, "progress")


def identification_only(s: OfflineSettings) -> OfflineSettings:
    """The settings of a stage that trains no controller (a measured record, `ts-analysis`): the model is
    the product, so it need not be invertible (`model.poly.max_zero` off; the bound costs the full plant's
    free run: 0.057 against 0.035 unconstrained, docs/results.md)."""
    poly = dataclasses.replace(s.model.poly, max_zero=None)
    return dataclasses.replace(s, model=dataclasses.replace(s.model, poly=poly))
