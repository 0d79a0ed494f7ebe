"""narmax-ctrl: two-stage neural-fuzzy predictive control of sampled nonlinear plants."""

__version__ = "0.1.0"
