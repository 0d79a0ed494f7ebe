# train-offline: the offline stage (identification and controller training).
defaults:
  - base_train_offline
  - plant: buck
  - scenario: paper
  - hydra: default
  - _self_

hydra:
  job:
    name: train_offline
