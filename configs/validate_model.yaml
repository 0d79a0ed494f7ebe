# validate-model: a train-offline folder's plant model against a measured record.
#   validate-model offline_dir=outputs/train_offline/<run> offline.data.path=record.csv offline.data.columns.u=input ...
defaults:
  - base_validate_model
  - hydra: default
  - _self_
  - experiment: null

hydra:
  job:
    name: validate_model
