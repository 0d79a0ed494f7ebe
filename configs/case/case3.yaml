# Case 3: the paper's two-stage adaptive predictive controller (offline and
# online stages). Not implemented yet.
defaults:
  - base_case3
  - _self_

Ts: null
