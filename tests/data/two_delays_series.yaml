# Two delays in series (tests/test_batch.py, tests/test_robust_active.py): a lag, then ta, then tb.
name: two-delays
parameters: {T: 0.01}
delays: {ta: 0.008, tb: 0.001}
variables: [z, w, y]
inputs: [u]
equations:
  lag: "T * der(z) + z = u"
  first: "w = z(t - ta)"
  second: "y = w(t - tb)"
channels:
  W: {output: y, input: u}
selection: {fmax: 50, tolerance: 0.05}
