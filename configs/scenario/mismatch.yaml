# The paper scenario with changes the identification data never saw: the load
# steps from 6 to 4 Ohm at 1 s and the supply sags from 30 to 26 V at 2 s. The
# paper's Delta is too small to matter; this is where online adaptation has to
# earn its place against a fixed controller. Run for 3 s: duration=3.
defaults:
  - base_scenario
  - /reference/base_reference@reference
  - _self_

name: mismatch
u_min: -1.0
u_max: 1.0
reference:
  kind: sine
  amplitude: 12.0
  omega: 30.0
  offset: 0.0
load_step: [1.0, 4.0]
vin_step: [2.0, 26.0]
