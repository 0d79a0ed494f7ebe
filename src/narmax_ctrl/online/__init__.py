"""The online stage (Section 3.2, Steps 4-5): Case 3's adaptive predictive controller.

The controller and its compiled kernels load on first use, so that reading
the settings (as the configuration schema does) stays light.
"""

from __future__ import annotations

from typing import Any

from .settings import Case3Settings

__all__ = ["AdaptivePredictive", "Case3Settings", "FuzzyJacobian", "NarxJacobian"]


def __getattr__(name: str) -> Any:
    if name == "AdaptivePredictive":
        from .case3 import AdaptivePredictive

        return AdaptivePredictive
    if name in ("FuzzyJacobian", "NarxJacobian"):
        from . import jacobians

        return getattr(jacobians, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
