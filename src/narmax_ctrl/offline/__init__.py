"""The offline stage (Section 3.2, Steps 1-3): data -> plant model -> inverse controller -> checkpoints.

- `settings`: what the stage is told (`OfflineSettings`); `scales`: the plant's scales;
- `identification`: Step 1 (excitation, condition (27), regressors);
- `problems`: the RLO training problems; `evaluation`: metrics, the ARX baseline, the inverse's structure;
- `prepare`: the settings resolved and checked before any simulation; `plant_model`: Step 2 (the fit, scored);
- `inverse`: Step 3 (the inverse controller, its structure check, retries and fallback);
- `outputs`: the result, checkpoints, metrics, figures and TensorBoard;
- `stage`: the pipeline on built objects (`train`); `measured`: on measured records (`train_records`);
- `cache`: the stage of a configuration, kept by its hash (`train_configured`, `load_or_train`).
"""

from typing import TYPE_CHECKING

from .._lazy import exports

#: imported on first use: `OfflineSettings` (and the configuration) without loading torch
_EXPORTS = {
    "CONTROLLER": "outputs",
    "PLANT_MODEL": "outputs",
    "IdentificationData": "identification",
    "LinearARX": "evaluation",
    "OfflineResult": "outputs",
    "OfflineSettings": "settings",
    "Provenance": "outputs",
    "config_hash": "cache",
    "identification_data": "identification",
    "inverse_structure": "evaluation",
    "load_cached": "cache",
    "load_checkpoints": "cache",
    "load_or_train": "cache",
    "model_metrics": "evaluation",
    "narx_problem": "problems",
    "train": "stage",
    "train_configured": "cache",
}

__getattr__, __dir__ = exports(__name__, _EXPORTS)

if TYPE_CHECKING:
    from .cache import config_hash, load_cached, load_checkpoints, load_or_train, train_configured
    from .evaluation import LinearARX, inverse_structure, model_metrics
    from .identification import IdentificationData, identification_data
    from .outputs import CONTROLLER, PLANT_MODEL, OfflineResult, Provenance
    from .problems import narx_problem
    from .settings import OfflineSettings
    from .stage import train

__all__ = ["CONTROLLER", "PLANT_MODEL", "IdentificationData", "LinearARX", "OfflineResult", "OfflineSettings",
           "Provenance", "config_hash", "identification_data", "inverse_structure", "load_cached", "load_checkpoints",
           "load_or_train", "model_metrics", "narx_problem", "train", "train_configured"]  # fmt: skip
