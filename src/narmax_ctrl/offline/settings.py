"""What the offline stage is told: the stage's part of the `offline:` node, with the run's seed and input bounds."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields

from .. import arguments as arg
from ..config import ControllerCfg, DataCfg, ExcitationCfg, ModelCfg, StageCfg


@dataclass
class OfflineSettings(StageCfg):
    """`StageCfg` (excitation, data, model, controller, threads) and what the run adds to it."""

    u_bounds: tuple[float, float] = (-1.0, 1.0)  # the scenario's input bounds
    seed: int = 0  # the run's seed
    progress: bool = True  # progress bars (log.progress)

    def __post_init__(self) -> None:
        self.u_bounds = arg.bounds(self.u_bounds, "u_bounds")
        for name, cls in (("excitation", ExcitationCfg), ("data", DataCfg), ("model", ModelCfg),
                          ("controller", ControllerCfg)):  # fmt: skip
            arg.instance(getattr(self, name), name, cls, f"a {cls.__name__} (narmax_ctrl.config)")
        arg.seed(self.seed)
        arg.integer(self.threads, "threads", 1, arg.MAX_THREADS)
        arg.flag(self.progress, "progress")

    @classmethod
    def of(cls, node: StageCfg, u_bounds: tuple[float, float], seed: int, progress: bool) -> OfflineSettings:
        """The settings of the stage a configuration's `offline:` node describes."""
        stage = {f.name: getattr(node, f.name) for f in fields(StageCfg)}
        return cls(**stage, u_bounds=u_bounds, seed=seed, progress=progress)


def identification_only(s: OfflineSettings) -> OfflineSettings:
    """The settings of a stage that trains no controller (a measured record, `ts-analysis`): the model is
    the product, so it need not be invertible (`model.poly.max_zero` off; the bound costs the full plant's
    free run: 0.057 against 0.035 unconstrained, docs/identification.md)."""
    poly = dataclasses.replace(s.model.poly, max_zero=None)
    return dataclasses.replace(s, model=dataclasses.replace(s.model, poly=poly))
