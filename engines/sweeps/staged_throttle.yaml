# Batch study of the staged-combustion engine (issue 7): three throttle levels (100, 85, 70 %)
# times +-10 % on the GG conversion delay tau22 and on the gas-duct delay tau26 = 27 variants,
# and the robust approximant set that meets the tolerance on all of them.
#
#   select-approximants --sweep engines/sweeps/staged_throttle.yaml --json results/throttle.json
#
# The throttle line (ASSUMED, not from the paper): the steady-state gas pressures scale with
# the throttle level, the pump outlet pressures with it as well (head ~ n^2, flow ~ n).  The
# parameters are re-evaluated, so everything derived from them (turbine pressure ratio piT,
# its slope a_pi, the nozzle coefficient kpsi ...) follows.  The delays are varied under
# 'delays:' (the delay only); varying the parameter t22 instead would move the same delay.
name: staged-combustion throttle line x delay tolerances
engine: ../staged_combustion.yaml
combine: product
together: [[pKb, p26b, p22b, ppob, ppfb, pkfb]]     # one throttle axis
parameters:
  pKb:  [16.0, 13.6, 11.2]
  p26b: [19.0, 16.15, 13.3]
  p22b: [32.0, 27.2, 22.4]
  ppob: [50.0, 42.5, 35.0]
  ppfb: [24.0, 20.4, 16.8]
  pkfb: [50.0, 42.5, 35.0]
delays:
  tau22: {percent: 10, num: 3}
  tau26: {percent: 10, num: 3}
settings: {fmax: 50, tolerance: 0.05}
