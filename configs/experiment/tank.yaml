# @package _global_
# The heated tank through the same pipeline: train-offline experiment=tank, run-online experiment=tank.
defaults:
  - override /plant: tank
  - override /scenario: tank

offline:
  model:
    S_y: 0.02          # temperatures of 20-70 degC scaled to about 1
  excitation:
    n_samples: 6000    # 12,000 s at Ts = 2 s
    block_s: 600.0
    slow_hold_min_s: 60.0
    slow_hold_max_s: 240.0
    lp_tau_s: 10.0
    fast_amp: 0.15
