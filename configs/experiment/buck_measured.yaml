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
  # the output is quantised to 0.2 V and has eight single-sample spikes of 0.6-1.6 V: those before the
  # test part are replaced by the median of their neighbours (records.despike). Chosen by blocked
  # cross-validation (scripts/blocked_cv.py, five folds): median free run 0.388 -> 0.247, worst
  # 0.754 -> 0.305 (docs/results.md, "The measured buck record")
  despike: 0.5
