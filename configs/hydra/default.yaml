# Every run and sweep writes under outputs/ (relative to the working directory).
run:
  dir: outputs/${hydra.job.name}/${now:%Y-%m-%d}_${now:%H-%M-%S}
sweep:
  dir: outputs/multirun/${hydra.job.name}/${now:%Y-%m-%d}_${now:%H-%M-%S}
  subdir: ${hydra.job.num}
# after a sweep: report the jobs whose configuration was refused (the others still run), exit 2 if any
callbacks:
  refused_jobs:
    _target_: narmax_ctrl.cli.RefusedJobs
