# export-c: the Case 3 controller of a run-online configuration as a C99 library
# (narmax_ctrl.h / narmax_ctrl.c). Same keys as run-online, plus export.dtype and export.out_dir.
defaults:
  - base_export_c
  - plant: buck
  - scenario: paper
  - case: case3
  - hydra: default
  - _self_
  - experiment: null   # a named preset (experiment=tank) overriding any of the above

hydra:
  job:
    name: export_c
