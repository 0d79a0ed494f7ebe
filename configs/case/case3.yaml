# Case 3: the two-stage adaptive predictive controller. The offline stage
# (NARMAX model and inverse fuzzy controller) is trained or taken from the
# cache; online, the PI-type correction teaches the feed-forward (Theorem 4,
# feedback-error learning) under leakage toward the offline weights, a learning
# band and a dead zone that reads the measurement noise. The
# paper's literal online stage is case=case3_paper; case.adapt=false freezes
# every online update. Every key of narmax_ctrl.config.Case3Cfg can be set.
defaults:
  - base_case3
  - _self_

Ts: null
