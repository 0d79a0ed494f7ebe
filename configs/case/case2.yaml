# Case 2, eq. (39): adaptive single neuron u = a tanh(b (e - phi) / 2). The
# paper's P_2 = 1200 and eta = 1; the adaptation law is ours (gradient of e^2/2,
# Euler at the controller period). Unstable at Ts = 1e-4; try case.Ts=2e-5.
defaults:
  - base_case2
  - _self_

Ts: null
eta: 1.0
P2: 1200.0
a0: 1.0
b0: 1.0
phi0: 0.0
