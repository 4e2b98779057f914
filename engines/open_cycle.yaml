# Gas-generator-cycle (open-cycle) engine without afterburning, linearized.
#
# A fuel-rich gas generator (GG) fed from the pump outlets drives the turbopump; the turbine
# exhaust is dumped overboard (choked turbine nozzle, fixed exhaust pressure), so the GG only
# acts on the chamber through the rotor.  Small delays: the 10 % rule tau + tau' < 0.1/fmax
# (= 0.002 s at 50 Hz) holds for both gas paths, and dropping every delay is nearly harmless
# (paper section 4: "for engines without afterburning this condition usually holds").
# Every number is ASSUMED (plausible for a LOX/kerosene open-cycle engine, p_K ~ 10 MPa).
# Every variable is a normalized deviation dx = (x - x_mean)/x_mean; time constants in s.
# Element equations as in staged_combustion.yaml (../shared/DOMAIN.md section 4).
#
# Results (exact model, computed with selector.roots.exact_roots / selector.frequency.gain;
# lambda = -delta f + j 2 pi f):
#   10 % rule: gas generator 0.0012 + 0.0005 = 0.0017 s, chamber 0.0014 + 0.0005 = 0.0019 s,
#     both < 0.1/50 = 0.002 s.
#   modes, exact: 7.21 Hz delta 0.51 (oxidizer feed), 11.29 Hz delta 0.42 (fuel feed),
#     1.64 Hz delta 44.6 (rotor-GG); real -43.5, -201, -348 1/s.  Stable.
#   modes, delays dropped: 7.22 Hz delta 0.52, 11.29 Hz delta 0.42, 1.22 Hz delta 54.6;
#     real -52, -201, -302 1/s: the delays barely move the spectrum.
#   max relative modulus error on (0, 50] Hz: all delays dropped 3.0 % (W_D) / 3.1 % (W_DG);
#     P1,1 everywhere 0.1 % / 0.0 %; T0,1 everywhere 8.5 % / 8.0 % (worse than dropping: its
#     amplitude error); P2,2 everywhere < 0.05 %.
name: open-cycle
description: >
  Gas-generator-cycle engine without afterburning (turbine exhaust dumped): suction lines,
  cavitating pumps, turbopump rotor, fuel-rich GG, main chamber.  Small delays (10 % rule
  holds).  Coefficients assumed.
parameters:
  # --- delays, s (ASSUMED; both gas paths sum to < 0.1/fmax = 0.002 s at 50 Hz) -------------
  tg: 0.0012            # conversion time in the GG
  tgr: 0.0005           # gas residence time in the GG
  tk: 0.0014            # conversion time in the main chamber
  tkr: 0.0005           # gas residence time in the main chamber
  # --- steady state, MPa ----------------------------------------------------------------------
  p1ob: 0.40            # oxidizer pump inlet
  p1fb: 0.30            # fuel pump inlet
  ppob: 18.0            # oxidizer pump outlet
  ppfb: 19.0            # fuel pump outlet
  p22b: 6.0             # GG
  pKb: 10.0             # main chamber
  # --- gas properties ---------------------------------------------------------------------------
  kappag: 1.15          # adiabatic exponent of the fuel-rich GG gas
  kappaK: 1.2           # adiabatic exponent of the chamber gas
  kgg: 0.35             # GG mixture ratio (fuel-rich)
  go: "kgg / (1 + kgg)"     # oxidizer share of the GG inflow
  gf: "1 / (1 + kgg)"       # fuel share of the GG inflow
  chig: 0.5             # d ln RT_gg / d ln k_gg (fuel-rich: more oxidizer -> hotter)
  kmK: 2.5              # chamber mixture ratio
  wo: "kmK / (1 + kmK)"     # oxidizer share of the chamber inflow
  wf: "1 / (1 + kmK)"       # fuel share
  chiK: 0.15            # d ln RT_K / d ln k_K
  # --- feed system --------------------------------------------------------------------------------
  T1o: 0.05             # oxidizer suction line inertance time constant L*G/(A*p1)
  f_cav_o: 7.0          # oxidizer suction line - cavity natural frequency, Hz
  Tco: "1 / ((2 * pi * f_cav_o)**2 * T1o)"   # cavitation compliance time constant
  r1o: 0.2              # oxidizer suction line resistance 2*dp_fr/p1
  T1f: 0.04             # fuel suction line inertance time constant
  f_cav_f: 11.0         # fuel suction line - cavity natural frequency, Hz
  Tcf: "1 / ((2 * pi * f_cav_f)**2 * T1f)"
  r1f: 0.2
  kcav_o: 2.0           # d ln(pump head) / d ln(p_in) - 1 near cavitation breakdown
  kcav_f: 2.0
  hn: 2.2               # d ln(pump head) / d ln n at constant flow
  hG: -0.3              # d ln(pump head) / d ln G at constant speed
  Tok: 0.04             # oxidizer pump -> chamber line + manifold inertance L*G/(A*dP)
  Tfk: 0.03             # fuel pump -> cooling jacket -> chamber inertance
  Tog: 0.01             # oxidizer pump -> GG line inertance
  Tfg: 0.01             # fuel pump -> GG line inertance
  wog: 0.012            # GG share of the oxidizer pump flow
  wfg: 0.04             # GG share of the fuel pump flow
  # --- turbopump -------------------------------------------------------------------------------------
  Tr: 0.04              # rotor time constant J*omega/M
  mu_o: 0.55            # oxidizer pump share of the turbine torque
  mu_f: "1 - mu_o"      # fuel pump share
  mn: "hn - 1"          # d ln M_pump / d ln n
  mG: "1 + hG"          # d ln M_pump / d ln G
  eta_u: 0.3            # d ln(turbine efficiency) / d ln(u/c_ad)
  piT: 20.0             # turbine pressure ratio (exhaust dumped)
  epsT: "(kappag - 1) / kappag"
  a_pi: "epsT * piT**(-epsT) / (1 - piT**(-epsT))"   # d ln L_ad / d ln p22 (fixed exhaust pressure)
delays:
  taug: tg
  taugr: tgr
  tauk: tk
  taukr: tkr
gas_paths:                 # for the 10 % rule tau + tau' < 0.1/fmax
  gas_generator: [taug, taugr]
  chamber: [tauk, taukr]
variables:
  - G1o      # oxidizer suction line flow
  - pino     # oxidizer pressure at the inducer (cavity)
  - Gpo      # oxidizer pump flow
  - ppo      # oxidizer pump outlet pressure
  - Gok      # oxidizer flow to the chamber
  - Gog      # oxidizer flow to the GG
  - G1f      # fuel suction line flow
  - pinf     # fuel pressure at the inducer
  - Gpf      # fuel pump flow
  - ppf      # fuel pump outlet pressure
  - Gfk      # fuel flow to the chamber
  - Gfg      # fuel flow to the GG
  - n        # rotor speed
  - MT       # turbine torque
  - p22      # GG pressure
  - RT221    # work capacity of the GG products
  - RT22e    # work capacity at the turbine inlet
  - Gm       # turbine (choked nozzle) flow
  - pK       # chamber pressure
  - RTK1     # work capacity of the chamber products
  - RTKe     # work capacity at the nozzle entry
  - Gn       # nozzle flow
inputs: [p1o, p1f]         # oxidizer and fuel pump inlet pressures
equations:
  suction_o: "T1o * der(G1o) = p1o - pino - r1o * G1o"
  cavity_o: "Tco * der(pino) = G1o - Gpo"
  pump_o_flow: "Gpo = (1 - wog) * Gok + wog * Gog"
  pump_o: "ppo = p1ob / ppob * (1 + kcav_o) * pino + (1 - p1ob / ppob) * (hn * n + hG * Gpo)"
  line_ok: "Tok * der(Gok) + 2 * Gok = ppob / (ppob - pKb) * ppo - pKb / (ppob - pKb) * pK"
  line_og: "Tog * der(Gog) + 2 * Gog = ppob / (ppob - p22b) * ppo - p22b / (ppob - p22b) * p22"
  suction_f: "T1f * der(G1f) = p1f - pinf - r1f * G1f"
  cavity_f: "Tcf * der(pinf) = G1f - Gpf"
  pump_f_flow: "Gpf = (1 - wfg) * Gfk + wfg * Gfg"
  pump_f: "ppf = p1fb / ppfb * (1 + kcav_f) * pinf + (1 - p1fb / ppfb) * (hn * n + hG * Gpf)"
  line_fk: "Tfk * der(Gfk) + 2 * Gfk = ppfb / (ppfb - pKb) * ppf - pKb / (ppfb - pKb) * pK"
  line_fg: "Tfg * der(Gfg) + 2 * Gfg = ppfb / (ppfb - p22b) * ppf - p22b / (ppfb - p22b) * p22"
  rotor: "Tr * der(n) = MT - mu_o * (mn * n + mG * Gpo) - mu_f * (mn * n + mG * Gpf)"
  turbine_torque: "MT = Gm + (1 - 0.5 * eta_u) * (RT22e + a_pi * p22) - (1 - eta_u) * n"
  gg_pressure: "tgr / kappag * der(p22) = go * Gog(t - taug) + gf * Gfg(t - taug) - Gm"
  gg_work: "RT221 = chig * (Gog(t - taug) - Gfg(t - taug))"
  gg_exit_temperature: "RT22e = RT221(t - taugr)"
  turbine_flow: "Gm = p22 - 0.5 * RT22e"       # choked turbine nozzle
  chamber_pressure: "tkr / kappaK * der(pK) = wo * Gok(t - tauk) + wf * Gfk(t - tauk) - Gn"
  chamber_work: "RTK1 = chiK * (Gok(t - tauk) - Gfk(t - tauk))"
  chamber_exit_temperature: "RTKe = RTK1(t - taukr)"
  nozzle: "Gn = pK - 0.5 * RTKe"               # choked nozzle
channels:
  W_D: {output: pK, input: p1o}     # chamber pressure / oxidizer pump inlet pressure
  W_DG: {output: pK, input: p1f}    # chamber pressure / fuel pump inlet pressure
selection: {fmax: 50, tolerance: 0.05}
