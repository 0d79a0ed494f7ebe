# run-online: one closed-loop experiment. Choose with case=..., scenario=..., plant=...
defaults:
  - base_run_online
  - plant: buck
  - scenario: paper
  - case: case3
  - hydra: default
  - _self_

hydra:
  job:
    name: run_online
