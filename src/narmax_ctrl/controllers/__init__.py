"""Discrete controllers behind one interface (`Controller`)."""

from .base import Controller, Observation
from .case1 import TSFuzzyIntegral
from .case2 import SingleNeuron
from .oracle import QuasiStaticInverse
from .pi import DiscretePI

__all__ = ["Controller", "DiscretePI", "Observation", "QuasiStaticInverse", "SingleNeuron", "TSFuzzyIntegral"]
