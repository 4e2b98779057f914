# Hand-written 2-variable model (used by tests/test_parser.py, checked term by term).
#   T x1' + x1 = k (x2(t - tau) + u)        T = 0.02 s, k = 0.5, tau = 0.01 s
#   x2 = -a x1 + 0.3 x1(t - 0.004)          a = 2 (a parameter expression)
name: two-var
description: toy model for the parser tests
parameters:
  T: 0.02
  k: 0.5
  a: "4 * k"
delays:
  tau: 0.01
variables: [x1, x2]
inputs: [u]
equations:
  first: "T * der(x1) + x1 = k * (x2(t - tau) + u)"
  second: "x2 = -a * x1 + 0.3 * x1(t - 0.004)"
channels:
  W: {output: x2, input: u}
selection: {fmax: 50, tolerance: 0.05}
