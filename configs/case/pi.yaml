# The practitioner's discrete PI at the same period (conditional-integration anti-windup). Its gains are
# DiscretePI's defaults (from scripts/tune_pi.py); change them with case.Kp=... case.Ki=...
defaults:
  - base_pi
  - _self_

Ts: null
