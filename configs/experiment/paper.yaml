# @package _global_
# The paper's pipeline as printed: the 5-8-1 network trained by RLO (eq. (28)), a black-box model of y (no
# echo: the paper's model knows nothing of the delay), and Case 3 exactly as the paper specifies it
# (case=case3_paper). train-offline experiment=paper trains the stage run-online experiment=paper uses (the
# same cache entry: of the case, the offline stage reads only its Ts).
defaults:
  - override /case: case3_paper

offline:
  model:
    kind: network
    echo: "off"
