# The practitioner's discrete PI at the same period (conditional-integration anti-windup).
defaults:
  - base_pi
  - _self_

Ts: null
Kp: 0.03            # from scripts/tune_pi.py (grid search, paper scenario, Ts = 1e-4)
Ki: 100.0
