"""Simulated plants behind one small interface (`Plant`)."""

from .base import Plant, SimResult
from .buck import BuckConverter, BuckParams
from .delay import DelayedOutput

__all__ = ["BuckConverter", "BuckParams", "DelayedOutput", "Plant", "SimResult"]
