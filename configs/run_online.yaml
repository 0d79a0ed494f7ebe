# run-online: one closed-loop experiment. Choose with case=..., scenario=..., plant=...
defaults:
  - base_run_online
  - plant: buck
  - scenario: paper
  - case: case3
  - hydra: default
  - _self_
  - experiment: null   # a named preset (experiment=tank) overriding any of the above

hydra:
  job:
    name: run_online
