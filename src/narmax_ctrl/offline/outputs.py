"""What the offline stage gives and writes: its result and provenance, the checkpoints, metrics.json,
validation.json, the figures and TensorBoard, and the partial save on Ctrl-C."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from torch import nn

from .. import artifacts, checkpoint, correlation, plots, rlo, tb, validation
from ..echo import Echo
from ..models import FuzzyController, PlantModel
from ..plants import Plant
from ..signals import Reference
from .settings import OfflineSettings

log = logging.getLogger(__name__)

PLANT_MODEL, CONTROLLER = "plant_model", "controller"
FIGURE_DPI = 120


@dataclass
class OfflineResult:
    """What the offline stage gives: the trained modules, their metrics, their folder, the hash and the period."""

    model: PlantModel
    controller: FuzzyController | None  # None: a model identified from measured records only
    metrics: dict[str, Any]
    cache_dir: Path  # the folder its checkpoints are in
    config_hash: str
    Ts: float  # the period it was identified at

    @property
    def echo(self) -> Echo | None:
        """The echo the model carries (`model.echo`), from the model's metrics."""
        e = self.metrics.get("model", {}).get("echo")
        return Echo.from_dict(e) if e else None


@dataclass(frozen=True)
class Provenance:
    """What a checkpoint records of where it came from: the configuration and its hash."""

    config: dict[str, Any]
    config_hash: str

    @classmethod
    def of(cls, plant: Plant, reference: Reference, settings: OfflineSettings) -> Provenance:
        """For a stage trained without a configuration (the Python API): the settings and the objects' types."""
        config = {"plant": type(plant).__qualname__, "Ts": plant.Ts, "reference": repr(reference),
                  "settings": dataclasses.asdict(settings)}  # fmt: skip
        return cls(config, hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()[:16])


def write_outputs(out_dir: Path, figs: dict[str, Any], results: dict[str, rlo.RLOResult | None], prov: Provenance,
                  metrics: dict[str, Any], report: dict[str, Any]) -> None:  # fmt: skip
    """metrics.json (first: it survives a full disk), validation.json, figures, TensorBoard (each figure drawn
    once, for its PNG file and TensorBoard; `results`: the RLO runs, None for a model no swarm trained)."""
    figs = figs | {"correlation": correlation.correlation_figure(report)}
    images = functools.cache(lambda: {name: plots.render(fig, FIGURE_DPI) for name, fig in figs.items()})

    def figures() -> None:
        (out_dir / "figures").mkdir(parents=True, exist_ok=True)
        for name, image in images().items():
            plots.save_png(out_dir / "figures" / f"{name}.png", image, FIGURE_DPI)

    try:
        artifacts.write_outputs(out_dir, metrics, {
            "validation.json": lambda: artifacts.write_json(out_dir / "validation.json",
                                                            validation.report_to_json(report)),
            "figures": figures,
            "tb": lambda: tb.write_offline(out_dir / "tb", runs(results), images(), tb.flatten(prov.config), metrics),
        })  # fmt: skip
    finally:
        for fig in figs.values():
            plots.close(fig)


def save(folder: Path, result: OfflineResult, prov: Provenance) -> None:
    """The two checkpoints and metrics.json into `folder`."""
    m, c = result.model, result.controller
    checkpoint.save(folder / f"{PLANT_MODEL}.pt", PLANT_MODEL, m, m.structure(), prov.config, prov.config_hash,
                    {**result.metrics["model"], "Ts": result.Ts})  # fmt: skip
    checkpoint.save(folder / f"{CONTROLLER}.pt", CONTROLLER, c, c.structure(), prov.config, prov.config_hash,
                    result.metrics["controller_structure"])  # fmt: skip
    artifacts.write_json(folder / "metrics.json", result.metrics)


def runs(results: dict[str, rlo.RLOResult | None]) -> dict[str, rlo.RLOResult]:
    """The RLO runs among `results` (a model fitted without a swarm has none)."""
    return {k: r for k, r in results.items() if r is not None}


def save_partial(out_dir: Path, prov: Provenance, results: dict[str, rlo.RLOResult | None],
                  models: dict[str, nn.Module], metrics: dict[str, Any] | None = None) -> None:  # fmt: skip
    """Ctrl-C: keep what was trained (best so far) in the run folder, never in the cache; then stop."""
    for kind, m in models.items():
        checkpoint.save(out_dir / f"{kind}.pt", kind, m, m.structure(), prov.config, prov.config_hash,
                        {"interrupted": True})  # fmt: skip
    partial = {"interrupted": True, "config_hash": prov.config_hash,
               "finished": [k for k, r in results.items() if r is None or not r.interrupted],
               "pso_history": {k: [] if r is None else r.history for k, r in results.items()}}  # fmt: skip
    for part, m in (metrics or {}).items():
        partial[part] = {k: v for k, v in m.items() if not k.startswith("_")}
    tb.write_offline(out_dir / "tb", runs(results), {}, tb.flatten(prov.config), None)
    artifacts.write_json(out_dir / "metrics.json", partial)
    log.warning("interrupted: the partial offline stage is in %s (not cached)", out_dir.resolve())
    raise KeyboardInterrupt
