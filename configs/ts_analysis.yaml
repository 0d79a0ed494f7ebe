# ts-analysis: identify the plant model at every Ts of a log grid (same excitation duration and
# RLO budget), plot sum|e_mod| against Ts (Fig. 1), find the corner (CSP) and the upper bound (UBSP).
defaults:
  - base_ts_analysis
  - plant: buck
  - scenario: paper
  - hydra: default
  - _self_
  - experiment: null

hydra:
  job:
    name: ts_analysis
