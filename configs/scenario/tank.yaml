# A reference for the heated tank: 45 + 10 sin(2 pi t / 300) degC, heater power u in [0, 1].
defaults:
  - base_scenario
  - /reference/base_reference@reference
  - _self_

name: tank
duration: 900.0       # three reference periods
report_dt: 2.0
u_min: 0.0
u_max: 1.0
reference:
  kind: sine
  amplitude: 10.0
  omega: 0.020943951023931952   # 2 pi / 300 s
  offset: 45.0
