# A first-order lag behind one delay (tests/test_batch.py, tests/test_batch_outputs.py).
name: lag-delay
parameters: {T: 0.01, t0: 0.002}
delays: {tau: t0}
variables: [z, y]
inputs: [u]
equations:
  lag: "T * der(z) + z = u"
  out: "y = z(t - tau)"
channels:
  W: {output: y, input: u}
selection: {fmax: 50, tolerance: 0.05}
