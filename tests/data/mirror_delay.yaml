# A lag behind one delay, seen twice (issue 21, tests/test_trust.py): y = z(t - tau) and the
# difference q = z(t - tau) - z.  On the modulus metric an approximant F and its mirror
# conj(F(j x)) score the same (|F| and |F - 1| are unchanged), so P1,1 and the all-pass
# (1 + z/2)/(1 - z/2), whose pole is at s = +2/tau, meet the tolerance alike.
name: mirror-delay
parameters: {T: 0.01, t0: 0.002}
delays: {tau: t0}
variables: [z, y, q]
inputs: [u]
equations:
  lag: "T * der(z) + z = u"
  out: "y = z(t - tau)"
  diff: "q = z(t - tau) - z"
channels:
  W: {output: y, input: u}
  Wd: {output: q, input: u}
selection: {fmax: 50, tolerance: 0.05}
