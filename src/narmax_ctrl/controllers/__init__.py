"""Discrete controllers behind one interface (`Controller`)."""

from .base import Controller, Observation
from .case1 import TSFuzzyIntegral

__all__ = ["Controller", "Observation", "TSFuzzyIntegral"]
