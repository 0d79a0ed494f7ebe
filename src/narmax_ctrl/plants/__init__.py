"""Simulated plants behind one small interface (`Plant`)."""

from .base import Plant, SimResult, measurement_rng
from .buck import BuckConverter, BuckParams
from .delay import DelayedOutput
from .tank import HeatedTank

__all__ = ["BuckConverter", "BuckParams", "DelayedOutput", "HeatedTank", "Plant", "SimResult", "measurement_rng"]
