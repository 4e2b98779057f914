# A pure gain behind a delay: det M(s) = 1, no characteristic roots at all (issue 21).
name: no-roots
delays: {tau: 0.002}
variables: [x, y]
inputs: [u]
equations:
  feed: "x = u"
  out: "y = 2 * x(t - tau)"
channels:
  W: {output: y, input: u}
selection: {fmax: 50, tolerance: 0.05}
