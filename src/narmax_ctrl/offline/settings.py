"""What the offline stage is told: the parts of the configuration it uses, with the run's input bounds."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..config import ControllerCfg, DataCfg, ExcitationCfg, ModelCfg


@dataclass(frozen=True)
class OfflineSettings:
    u_bounds: tuple[float, float] = (-1.0, 1.0)  # the scenario's input bounds
    excitation: ExcitationCfg = field(default_factory=ExcitationCfg)
    data: DataCfg = field(default_factory=DataCfg)
    model: ModelCfg = field(default_factory=ModelCfg)
    controller: ControllerCfg = field(default_factory=ControllerCfg)
    seed: int = 0
    progress: bool = True
