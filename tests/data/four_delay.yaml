# Four delays (issue 21, tests/test_trust.py): a gas generator, a turbine pass (residence time
# tau_r), a chamber fed by the turbine gas (tau_g) and a feed line (tau_c), a pressure feedback (tau_f).
name: four-delay
parameters: {Tg: 0.003, Tc: 0.002, Tf: 0.004, kinj: 0.6}
delays: {tau_g: 0.006, tau_r: 0.004, tau_c: 0.005, tau_f: 0.003}
variables: [pg, pt, pc, mf]
inputs: [u]
equations:
  gg: "Tg * der(pg) + pg = u - 0.4 * pc(t - tau_f)"
  turbine: "pt = pg(t - tau_r)"
  chamber: "Tc * der(pc) + pc = 0.7 * pt(t - tau_g) + 0.3 * mf(t - tau_c)"
  feed: "Tf * der(mf) + mf = pt - kinj * pc"
channels:
  W_c: {output: pc, input: u}
  W_g: {output: pg, input: u}
selection: {fmax: 50, tolerance: 0.05}
