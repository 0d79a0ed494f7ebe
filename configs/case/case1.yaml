# Case 1, eq. (38): T-S fuzzy state feedback with integral term (the paper's
# gains from its ref. [28]). As printed it is unstable at Ts = 1e-4; try case.Ts=1e-5.
defaults:
  - base_case1
  - _self_

Ts: null            # controller period; null means plant.Ts
K1: [[0.0476, 0.9348], [0.0476, 0.9348]]   # state gains [i_L, v_C] per rule
K2: [-426.4969, -426.4969]                 # integral gain per rule
premise: v_C        # membership variable: i_L | v_C | y
premise_lo: -30.0
premise_hi: 30.0
