# @package _global_
# The measured buck-converter record shipped with the package (SysIdentPy's public data, MIT licence;
# narmax_ctrl/datasets/README.md): 1,001 samples at 1e-5 s. train-offline experiment=buck_measured
# identifies the plant model on its first 60 % and reports on the last 20 % (held out).
data:
  path: ${dataset:buck_id.csv}
  columns:
    u: input
    y: y
    t: sampling_time
