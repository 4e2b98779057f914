# A pure transport delay, y(t) = u(t - tau): the channel gain is W = e^{-j w tau} exactly, so
# the selection's answer follows from closed forms (tests/test_search.py):
#   complex metric, 'none':  |1 - e^{-jx}| = 2 sin(x/2),  x = 2 pi fmax tau;
#   modulus metric: every all-pass approximant and 'none' have zero error.
name: one-delay
delays:
  tau: 0.002            # s; x_max = 2 pi 50 0.002 = 0.628
gas_paths:
  duct: [tau]
variables: [x, y]
inputs: [u]
equations:
  source: "x = u"
  delay: "y = x(t - tau)"
channels:
  W: {output: y, input: u}
selection: {fmax: 50, tolerance: 0.05}
