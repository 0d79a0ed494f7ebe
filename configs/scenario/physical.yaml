# A reference the converter can reach with a real duty ratio u in [0, 1].
defaults:
  - base_scenario
  - /reference/base_reference@reference
  - _self_

name: physical
u_min: 0.0
u_max: 1.0
reference:
  kind: sine
  amplitude: 4.0
  omega: 30.0
  offset: 12.0
