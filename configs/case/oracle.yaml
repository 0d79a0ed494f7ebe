# The exact quasi-static inverse of the known plant as pure feed-forward: no
# controller a user could build without the plant's equations, a yardstick.
defaults:
  - base_oracle
  - _self_

Ts: null
