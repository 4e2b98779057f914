# Neutral type, exact model UNSTABLE (issue 21): the delayed algebraic coupling 1.5 g(t - tau) has
# difference-operator spectral radius 1.5: root chains at Re s = ln(1.5)/tau > 0.
name: neutral-unstable
parameters: {theta: 0.002, kinj: 0.8}
delays: {tau: 0.003}
variables: [p, g]
inputs: [pt]
equations:
  chamber: "theta * der(p) + p = g"
  injector: "g = pt - kinj * p + 1.5 * g(t - tau)"
channels:
  W: {output: p, input: pt}
selection: {fmax: 100, tolerance: 0.05}
