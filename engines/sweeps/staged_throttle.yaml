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
#
# Every level is a percentage of the engine file's own value (of_nominal), so the 100 % point
# IS engines/staged_combustion.yaml (variant 'pKb=100%,tau22+0%,tau26+0%') and follows any
# re-tuning of it.  See docs/sweep-file.md.
name: staged-combustion throttle line x delay tolerances
engine: ../staged_combustion.yaml
combine: product
together: [[pKb, p26b, p22b, ppob, ppfb, pkfb]]     # one throttle axis
parameters:
  pKb:  {of_nominal: [100, 85, 70]}
  p26b: {of_nominal: [100, 85, 70]}
  p22b: {of_nominal: [100, 85, 70]}
  ppob: {of_nominal: [100, 85, 70]}
  ppfb: {of_nominal: [100, 85, 70]}
  pkfb: {of_nominal: [100, 85, 70]}
delays:
  tau22: {percent: 10, num: 3}
  tau26: {percent: 10, num: 3}
settings: {fmax: 50, tolerance: 0.05}
