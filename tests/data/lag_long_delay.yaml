# Stable for every delay (issue 21): theta p' + p = g(t - tau), g = pt - 0.8 p, |theta s + 1| >= 1 > 0.8
# on Re s >= 0; a long delay crowds the roots onto the imaginary axis.
name: lag-long
parameters: {theta: 0.002, kinj: 0.8}
delays: {tau: 1.0e4}
variables: [p, g]
inputs: [pt]
equations:
  chamber: "theta * der(p) + p = g(t - tau)"
  injector: "g = pt - kinj * p"
channels:
  W: {output: p, input: pt}
selection: {fmax: 1.0e-5, tolerance: 0.05}
