# The paper's PWM buck converter, eq. (1b). Every value of the schema
# (narmax_ctrl.config.BuckCfg) can be overridden: plant.Ts=1e-5 plant.delay=false ...
# The nominal model (1a) is plant.uncertainty=false plant.delay=false.
defaults:
  - base_buck
  - _self_

Ts: 1.0e-4          # sampling period every case uses unless case.Ts overrides it [s]
integrator: zoh     # zoh (exact hold-interval step) | solve_ivp (reference, slow)
uncertainty: true   # Delta(t) = 0.52 sin(2 pi t / 3) on the load
delay: true         # zeta v_o(t - tau(t)) output term
