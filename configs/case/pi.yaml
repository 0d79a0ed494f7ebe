# The practitioner's discrete PI at the same period (conditional-integration anti-windup).
defaults:
  - base_pi
  - _self_

Ts: null
Kp: 0.04
Ki: 100.0
