# The paper's scenario: r = 12 sin(30 t). Its negative half needs u < 0, which
# a real duty ratio cannot give, so u is bounded to [-1, 1] here (what the
# paper must have simulated). Use scenario=physical for a reachable target.
defaults:
  - base_scenario
  - /reference/base_reference@reference
  - _self_

name: paper
u_min: -1.0
u_max: 1.0
reference:
  kind: sine
  amplitude: 12.0
  omega: 30.0
  offset: 0.0
