"""The online stage (Section 3.2, Steps 4-5): Case 3's adaptive predictive controller."""

from typing import TYPE_CHECKING

from .._lazy import exports

#: imported on first use: the configuration schema reads `Case3Settings` without loading torch
_EXPORTS = {
    "AdaptivePredictive": "case3",
    "Case3Settings": "settings",
    "FuzzyJacobian": "jacobians",
    "NarxJacobian": "jacobians",
}

__getattr__, __dir__ = exports(__name__, _EXPORTS)

if TYPE_CHECKING:
    from .case3 import AdaptivePredictive
    from .jacobians import FuzzyJacobian, NarxJacobian
    from .settings import Case3Settings

__all__ = ["AdaptivePredictive", "Case3Settings", "FuzzyJacobian", "NarxJacobian"]
