# Paper Appendix F, strict-feedback extension: x1' = x2 + f1(x1), x2' = f2(x1, x2) + U(t - D),
#   y = x1, with f1 = p x1^2/(1 + x1^2), f2 = -b x2 + q sin(x1)
# (the StrictFeedback FMU, p = 0.5, b = 1, q = 0.2). The reference state X*(v) and the
# feed-forward R(v, S) follow from Lie derivatives along the exosystem (agents/model.py).
name: strict-feedback
description: Strict-feedback nonlinear followers tracking y0 = sin t with D = D̂ = 0.15 s.
time: {stop: 20.0, control_period: 0.001, record_interval: 0.01}
leader: {S: [[0, 1], [-1, 0]], v0: [0, 1]}
network:
  edges:
    - {from: leader, to: f1, period: 0.01}
    - {from: f1, to: f2, period: 0.02}
    - {from: f2, to: f4, period: 0.02}
    - {from: f4, to: f3, period: 0.01}
  self_periods: {f1: 0.01, f2: 0.01, f3: 0.02, f4: 0.02}
  seed: 1
observer:
  kappa1: 3
  kappa2: 3
  trigger: {policy: petm, delta_S: 0.1, delta_v: 0.1, gamma_S: 0.5, gamma_v: 0.5}
followers:
  defaults:
    plant:
      fmu: ../fmus/StrictFeedback.fmu
      input: u
      output: [x1, x2]
      parameters: {p: 0.5, b: 1.0, q: 0.2}
    model: ["0.5*x1**2/(1 + x1**2)", "-x2 + 0.2*sin(x1)"]
    delay: 0.15
    delay_estimate: 0.15
    gain: [-4, -4]
  agents:
    f1: {plant: {start: {x1: 1.0, x2: 0.0}}}
    f2: {plant: {start: {x1: -0.5, x2: 0.0}}}
    f3: {plant: {start: {x1: 0.8, x2: 0.0}}}
    f4: {plant: {start: {x1: -1.2, x2: 0.0}}}
