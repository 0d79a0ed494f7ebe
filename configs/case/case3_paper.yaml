# Case 3 exactly as the paper specifies its online stage: the P-type predictive
# term u_X = K1 e under the switch s, Theorems 2 and 3 adapting the model and
# the controller, no Theorem 4 and none of the robust-learning protections.
# (The default case=case3 is the robust feedback-error-learning line.)
defaults:
  - base_case3
  - _self_

name: case3
Ts: null
predictive: p
switch_s: true
adapt_model: true
adapt_controller: true
theorem4: false
alpha_X: 0.1
Ki_X: 50.0
teach: u_X
leak: 0.0
learn_band: 0.0
jump_hold: 0.0
soft_start: 0.0
