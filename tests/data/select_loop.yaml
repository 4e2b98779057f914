# One delayed feedback loop, x' + a x + b x(t - tau) = k u (the time-lag chamber of DOMAIN.md
# section 4 in another scaling).  W = k / (jw + a + b e^{-jw tau}); with an approximant F the
# gain is k / (jw + a + b F(jw tau)), so the error curves have closed forms.  Stable:
# tau = 0.02 < arccos(-a/b)/sqrt(b^2 - a^2) = 0.0277 s; a resonance near 9 Hz.
name: loop
parameters:
  a: 5.0
  b: 60.0
  k: 65.0
delays:
  tau: 0.02
variables: [x]
inputs: [u]
equations:
  loop: "der(x) + a * x + b * x(t - tau) = k * u"
channels:
  W: {output: x, input: u}
selection: {fmax: 50, tolerance: 0.05}
