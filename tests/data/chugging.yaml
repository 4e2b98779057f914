# Time-lag combustion chamber ("chugging"), DOMAIN.md section 4:
#   theta phi' + phi = mu(t - tau),   mu = -a phi + v
# phi: chamber pressure deviation, mu: injector flow deviation, v: feed-pressure forcing.
# Closed form: W = phi / v = e^{-s tau} / (theta s + 1 + a e^{-s tau}).
# a = p_c / (2 dp_inj) = 0.8 <= 1: stable for every tau (numbers assumed, not from the paper).
name: chugging
parameters:
  theta: 0.002         # s, chamber residence time (assumed)
  pc_over_dpinj: 1.6
  a: "pc_over_dpinj / 2"
delays:
  tau: 0.003           # s, combustion time lag (assumed)
gas_paths:
  chamber: [tau]
variables: [phi, mu]
inputs: [v]
equations:
  chamber: "theta * der(phi) + phi = mu(t - tau)"
  injector: "mu = -a * phi + v"
channels:
  W: {output: phi, input: v}
  W_mu: {output: mu, input: v}
selection: {fmax: 100, tolerance: 0.05}
