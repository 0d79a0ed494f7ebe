# A plug-in scenario: the package's scenario schema, with the user's reference class.
defaults:
  - base_scenario
  - _self_

name: motor_square
u_min: 0.0
u_max: 1.0
duration: 6.0
report_dt: 5.0e-3
reference:
  _target_: motor_plugin.SmoothSquare
  offset: 50.0
  amplitude: 20.0
  omega: 2.0
