# Two-delay chugging loop (for the stability-map tests): a combustion lag tau1 and a second,
# fixed feedback path b x(t - tau2) (a feed-line return, ASSUMED):
#   theta x' + x + a x(t - tau1) + b x(t - tau2) = v
# characteristic function  theta s + 1 + a e^{-s tau1} + b e^{-s tau2}.
name: chugging-two-delays
parameters:
  theta: 0.002
  a: 1.0
  b: 0.6
delays:
  tau1: 0.002
  tau2: 0.0015
variables: [x]
inputs: [v]
equations:
  chamber: "theta * der(x) + x + a * x(t - tau1) + b * x(t - tau2) = v"
channels:
  W: {output: x, input: v}
selection: {fmax: 250, tolerance: 0.05}
