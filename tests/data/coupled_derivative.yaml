# A gas volume whose balance has two derivatives (paper eq. 1 style, theta (p' - RT') = ...),
# with RT algebraic and delayed: the explicit ODE needs the combination p - RT as its state.
name: coupled-derivative
parameters: {theta: 0.004, chi: 0.6}
delays: {tau: 0.005, taur: 0.002}
variables: [p, RT, G]
inputs: [u]
equations:
  volume: "theta * (der(p) - der(RT)) = G(t - tau) - (p - 0.5 * RT)"
  temperature: "RT = chi * G(t - taur)"
  flow: "G = -0.7 * p + u"
channels:
  W: {output: p, input: u}
