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
model:
  poly:
    # select the terms twice more with the noise part projected out (offline.structure), chosen on the
    # validation part's free run (0.236 / 0.231 / 0.191 for 0 / 1 / 2 passes); the held-out test part
    # 0.271 -> 0.253 (docs/results.md, "The measured buck record")
    noise_passes: 2
