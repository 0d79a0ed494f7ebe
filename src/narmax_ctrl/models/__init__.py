"""The offline stage's trainable models: the NARMAX plant model and the fuzzy controller."""

from .fuzzy import FuzzyController
from .narx import NarxPlant

__all__ = ["FuzzyController", "NarxPlant"]
