"""Measured records shipped with the package; find one with `narmax_ctrl.records.dataset_path(name)`."""
