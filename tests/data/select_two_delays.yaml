# A small two-delay, three-link model for search-versus-exhaustive tests (numbers assumed):
#   x' + 20 x + 15 x(t - t1) + 5 y(t - t2) = 20 u
#   0.05 y' + y = x(t - t2)
# Delay t2 has two links (y and x), so per-delay choices cost twice the order.
name: two-delays
delays:
  t1: 0.01
  t2: 0.02
gas_paths:
  first: [t1]
  second: [t2]
variables: [x, y]
inputs: [u]
equations:
  fast: "der(x) + 20 * x + 15 * x(t - t1) + 5 * y(t - t2) = 20 * u"
  slow: "0.05 * der(y) + y = x(t - t2)"
channels:
  W: {output: y, input: u}
  V: {output: x, input: u}
selection: {fmax: 50, tolerance: 0.05}
