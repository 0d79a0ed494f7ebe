# train-offline: the offline stage (Section 3.2, Steps 1-3): excite the plant,
# identify the NARMAX model, train the inverse fuzzy controller, write checkpoints.
defaults:
  - base_train_offline
  - plant: buck
  - scenario: paper
  - case: null       # only a case's Ts reaches the offline stage (a preset may name one)
  - hydra: default
  - _self_
  - experiment: null   # a named preset (experiment=tank) overriding any of the above

hydra:
  job:
    name: train_offline
