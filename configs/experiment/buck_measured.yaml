# @package _global_
# The measured buck-converter record shipped with the package (SysIdentPy's public data, MIT licence;
# narmax_ctrl/datasets/README.md): 1,001 samples at 1e-5 s. train-offline experiment=buck_measured
# chooses and fits the plant model on its first 80 % (training and validation parts) and reports on the last 20 %
# (held out). The held-out protocol of docs/identification.md: 'offline.data.split=[0.45,0.15,0.40]'.
offline:
  data:
    path: ${dataset:buck_id.csv}
    columns:
      u: input
      y: y
      t: sampling_time
    # the output is quantised to 0.2 V and has single-sample spikes of 0.6-1.6 V: those before the test part
    # are replaced by the median of their neighbours (records.despike). The model (degree, size, noise order) is
    # chosen by blocked cross-validation of its free run on the training and validation parts
    # (offline.model.poly.selection: auto = cv for a measured record); docs/identification.md, "The measured buck record"
    despike: 0.5
