"""The online stage (Section 3.2, Steps 4-5): Case 3's adaptive predictive controller."""

from .case3 import AdaptivePredictive
from .jacobians import FuzzyJacobian, NarxJacobian
from .settings import Case3Settings

__all__ = ["AdaptivePredictive", "Case3Settings", "FuzzyJacobian", "NarxJacobian"]
