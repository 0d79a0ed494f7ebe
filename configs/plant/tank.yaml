# The second plant: a heated tank with a transport delay (narmax_ctrl.plants.HeatedTank).
# Use it through the preset experiment=tank, which also sets the scenario, the grids and the scalers.
defaults:
  - base_tank
  - _self_

Ts: 2.0
