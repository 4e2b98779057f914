# Feed lines - staged-combustion sustainer engine (oxidizer-rich preburner), linearized.
#
# Structure after Khoryak & Dolgopolov (2017), section 4: oxidizer and fuel suction lines (the
# engine's inlet ducts, pump inlet flange -> inducer) with cavitating pump inlets, oxidizer pump, fuel pump with a kick stage feeding the gas generator
# (GG, preburner), turbopump rotor, GG (paper eqs. 1-3), gas duct (turbine exhaust -> main
# chamber gas injector), main chamber with choked nozzle, GG fuel flow regulator.  The paper's
# coefficients are not published: every number below is ASSUMED (plausible for a large
# LOX/kerosene staged-combustion engine) unless it is one of the paper's five delays.
#
# Every variable is a normalized deviation dx = (x - x_mean)/x_mean of its own mean value;
# pressures p (MPa mean values below), mass flows G, rotor speed n, torques M, work capacity
# RT = R*T of gas.  Time constants in seconds.
#
# Element equations (../shared/DOMAIN.md section 4):
#   suction line  T1 dG1/dt = p1 - p_in - r1 G1                    (inertance, friction)
#   cavity        Tc dp_in/dt = G1 - G_pump                        (cavitation compliance)
#   pump          p_out = (p1/p_out)(1 + kcav) p_in + (dP/p_out)(hn n + hG G)
#   line+injector T dG/dt + 2 G = (p_up/dP) p_up - (p_dn/dP) p_dn   (quadratic loss, dP = p_up - p_dn)
#   rotor         Tr dn/dt = M_T - sum mu_i M_pump_i
#   gas volume    theta dp/dt = sum w G_in(t - tau) - G_out,  theta = tau'/kappa (residence/kappa)
#   combustion    RT = chi (G_ox - G_fuel)(t - tau), transported to the exit: RT_e = RT(t - tau')
#   choked nozzle G = p - RT/2
#   mixing        Tmix dRT_out/dt + RT_out = RT_in                  (temperature-wave dispersion)
#
# Results (computed with the library: selector.roots.exact_roots, delay-free generalized
# eigenvalues of (-(B + C S), D) continued by Newton as every delay grows from 0 (the method of
# tests/test_engines.py), selector.frequency.gain, and the main command
# `select-approximants engines/staged_combustion.yaml --fmax 50`, 1.3 s;
# lambda = -delta f + j 2 pi f):
#   modes, exact (0 <= f <= 60 Hz): 15.57 Hz delta 1.25 (turbopump-GG loop), 34.17 Hz delta 1.50
#     (oxidizer inlet/cavitation), 36.82 Hz delta 1.45 (fuel inlet/cavitation), 8.36 Hz delta
#     7.46 and 40.53 Hz delta 5.38 (delay-born, no delay-free counterpart); real -17.5, -204,
#     -314, -828 1/s.  Stable (all Re s < 0).  Above the band: 64.5 Hz delta 0.10 (delay-born,
#     lightly damped but stable; nothing else with Re s > -40 up to 300 Hz).
#   modes, delays dropped: 10.44 Hz delta 13.4 (turbopump-GG, heavily damped; continues to the
#     15.57 Hz mode), 34.05 Hz delta 1.55, 36.75 Hz delta 1.48; real -23.8, -59.4, -239, -1914.
#     The delays shift the turbopump-GG mode 10.44 -> 15.57 Hz (+49 %) and its decrement
#     13.4 -> 1.25 (/10.7); the inlet (feed) modes move by < 0.4 %.
#     (Paper: 8 -> 14 Hz, 5 -> 0.9; feed modes unaffected.  Qualitatively the same.)
#   gains on (0, 50] Hz: |W_D| peaks at 16.0 Hz, min/max = 0.17 (at 50 Hz); |W_DG| peaks at
#     16.6 Hz, min/max = 0.20 (at 50 Hz): no notches, the relative error is meaningful.
#     Dropping all delays changes |W_D| by up to 84 % and |W_DG| by up to 55 % in 5-20 Hz.
#   10 % rule fails for every gas path (GG 15.9 ms, duct 32 ms, chamber 4.2 ms > 2 ms).
#   selection (tolerance 5 %, max order 6): 7 added states, max error 3.31 % --
#     tau22r P1,1 (2 links: 2 states), tau22 Pi3,3 (3), tau26 T0,1 (1), taukcr none, taukc P1,1
#     (1); W_D 3.26 % at 12.7 Hz, W_DG 3.31 % at 9.9 Hz.  Pareto front: 0 states 83.7 %,
#     3 states 28.8 %, 4 states 18.4 %, 5 states 6.8 %, 6 states 5.3 %, 7 states 3.3 %.
#   comparisons: all none 83.7 %; all P1,1 30.1 % (6 states); all T0,1 85.8 % (6 states);
#     preliminary phase-chart choice at 15 deg / 5 % (P1,1, Pi2,2, Pi5,5, P1,1, P1,1) 11 states
#     and 5.24 % -- more states than the selection and still not within tolerance; the paper's
#     preliminary choice (P1,1, P3,3, P4,4, T0,1, T0,1) 11 states, 19.8 %; the paper's final
#     choice (T0,1, P2,2, P2,2, none, none) 6 states, 29.6 %; the selection with taukc dropped
#     too 19.9 % (W_DG at 50 Hz).
#   Differences from the paper: the GG combustion delay tau22 needs third order here (the GG
#     pressure - oxidizer line loop keeps it active up to 50 Hz), the duct delay only first order
#     (its temperature wave is smoothed by the assumed mixing), and the chamber fuel lag taukc
#     first order (it phases the direct fuel path against the turbopump path in W_DG).
#
# How the ASSUMED numbers were chosen (re-tuned for issue 3): a scratch optimizer over the
# marked coefficients, within the plausible ranges noted next to them, for (1) a lightly damped
# turbopump-GG mode in 5-20 Hz shifted markedly by the delays, (2) no deep notches of |W_D|,
# |W_DG| on (0, 50] Hz, (3) a large effect of the delays on |W| at resonance, (4) a modest
# minimal approximant set; then rounded.  The structural choices behind (2): the inputs are the
# pump inlet flange pressures (paper's definition of W_D, W_DG), so the long feed lines'
# resonances are not part of the gains; the duct temperature wave is dispersed by mixing
# (two lags), so the 48 ms GG + duct transport path does not comb the gains; the chamber
# RT hardly depends on its mixture ratio (chiK ~ 0), so the direct fuel path of W_DG is not
# cancelled by the turbopump path.
name: staged-combustion
description: >
  Feed lines - staged-combustion sustainer engine (oxidizer-rich preburner): pump inlet ducts
  with cavitating inducers, pumps, kick pump, turbopump rotor, gas generator (paper eqs. 1-3),
  gas duct with temperature-wave mixing, main chamber, GG fuel flow regulator; the paper's five
  delays.  Coefficients assumed.
parameters:
  # --- the paper's delays (s), section 4 -------------------------------------------------
  t22r: 0.0049          # tau'22: gas residence time in the GG
  t22: 0.011            # tau22: conversion time of the propellants in the GG
  t26: 0.032            # tau26: gas residence (temperature transport) time in the gas duct
  tKr: 0.0019           # tau'kc: gas residence time in the main chamber
  tK: 0.0023            # tau_kc: conversion time of the fuel in the main chamber
  # --- steady state, MPa (ASSUMED) --------------------------------------------------------
  p1ob: 0.45            # oxidizer pump inlet
  p1fb: 0.35            # fuel pump inlet
  ppob: 46.0            # oxidizer pump outlet (GG oxidizer line + injector drop 14 MPa)
  ppfb: 24.0            # fuel pump (main stage) outlet
  pkfb: 51.0            # kick-stage outlet (fuel to the GG)
  p22b: 32.0            # GG (preburner)
  p26b: 19.0            # gas duct (turbine exhaust)
  pKb: 16.0             # main chamber
  dpregb: 3.0           # pressure drop across the GG fuel regulator
  # --- gas properties (ASSUMED) -------------------------------------------------------------
  kappa22: 1.35         # adiabatic exponent of the oxidizer-rich GG gas
  kappaK: 1.2           # adiabatic exponent of the chamber gas
  k22: 40.0             # GG mixture ratio (oxidizer/fuel mass)
  g220: "k22 / (1 + k22)"   # oxidizer share of the GG inflow
  g222: "1 / (1 + k22)"     # fuel share of the GG inflow
  chi22: -1.35          # d ln RT22 / d ln k22 (oxidizer-rich: more oxidizer -> cooler gas); ASSUMED
  kmK: 2.6              # main chamber mixture ratio
  wg: "(kmK + g222 / g220 * kmK) / (1 + kmK)"   # mass share of the GG gas in the chamber inflow
  wf: "1 - wg"          # mass share of the liquid fuel in the chamber inflow
  chiK: -0.05           # d ln RT_K / d ln k_K: k_K = 2.6 is just above the maximum of RT(k) of
                        # LOX/kerosene (RT peaks below the stoichiometric 3.4), so RT_K hardly
                        # depends on k_K; ASSUMED
  T26b: 750.0           # GG gas temperature, K (ASSUMED)
  TKb: 3600.0           # chamber temperature, K (ASSUMED)
  h26: "wg * T26b / TKb"    # enthalpy share of the GG gas in the chamber products' RT
  # --- feed system (ASSUMED) -----------------------------------------------------------------
  # The inputs p1o, p1f are the pressures at the pump inlet flanges (the paper's dP_1O, dP_1G,
  # "at the inlet of the oxidizer pump and of the fuel pump"); the feed lines from the tanks are
  # upstream of them and not part of the engine gains.  The "suction line" elements below are the
  # engine's own inlet ducts, flange -> inducer cavitation zone (~0.2 m, T = L*G/(A*p1)).
  T1o: 0.005            # oxidizer inlet duct inertance time constant L*G/(A*p1)
  f_cav_o: 35.0         # oxidizer inlet duct - cavity natural frequency, Hz
  Tco: "1 / ((2 * pi * f_cav_o)**2 * T1o)"   # cavitation compliance time constant
  r1o: 0.5              # oxidizer inlet duct + inducer inlet loss 2*dp/p1 (dp ~ 0.11 MPa)
  T1f: 0.005            # fuel inlet duct inertance time constant
  f_cav_f: 37.0         # fuel inlet duct - cavity natural frequency, Hz
  Tcf: "1 / ((2 * pi * f_cav_f)**2 * T1f)"
  r1f: 0.5              # (dp ~ 0.09 MPa)
  kcav_o: 1.6           # d ln(pump head) / d ln(p_in) - 1 in the cavitating regime, oxidizer
  kcav_f: 1.4           # the same, fuel
  hn: 2.2               # d ln(pump head) / d ln n at constant flow
  hG: -0.1              # d ln(pump head) / d ln G at constant speed (flat H-Q curve at design)
  Tdo: 0.003            # oxidizer pump -> GG injector line inertance L*G/(A*dP) (short line)
  Tdfk: 0.0078          # fuel pump -> cooling jacket -> chamber injector inertance
  Tdfg: 0.0055          # kick stage -> regulator -> GG fuel injector inertance
  wfg: 0.084            # GG share of the fuel pump flow
  wfk: "1 - wfg"        # chamber share of the fuel pump flow
  Treg: 0.0052          # GG fuel flow regulator time constant
  Kreg: 45.0            # regulator gain: area deviation per flow deviation (stiff regulator)
  # --- turbopump (ASSUMED) ---------------------------------------------------------------------
  Tr: 0.012             # rotor time constant J*omega/M (literature 11-34 ms)
  mu_o: 0.55            # oxidizer pump share of the turbine torque
  mu_k: 0.06            # kick stage share
  mu_f: "1 - mu_o - mu_k"   # fuel main stage share
  mn: "hn - 1"          # d ln M_pump / d ln n (torque = flow*head/speed)
  mG: "1 + hG"          # d ln M_pump / d ln G
  eta_u: 0.35           # d ln(turbine efficiency) / d ln(u/c_ad), below the optimum u/c
  piT: "p22b / p26b"    # turbine pressure ratio
  epsT: "(kappa22 - 1) / kappa22"
  a_pi: "epsT * piT**(-epsT) / (1 - piT**(-epsT))"   # d ln L_ad / d ln piT (adiabatic work)
  rT: "1 / piT"
  # --- temperature (entropy) wave in the turbine and gas duct (ASSUMED) ------------------------
  # The paper's tau26 is kept as a pure transport delay (plug flow); turbulent mixing in the
  # turbine blade rows and the duct disperses the temperature wave, modelled as two mixing
  # stages in series, each a first-order lag.  This smooths the duct exit temperature above
  # ~1/(2 pi Tmix26) = 6 Hz, so the tau26 path does not comb the gains at high frequency.
  Tmix26: 0.025         # time constant of each mixing stage, s
  # d ln G / d ln p_in - 1 of the (subcritical) turbine nozzle, from the flow function psi(rT):
  kpsi: "-0.5 * (2 / kappa22 * rT**(2 / kappa22) - (kappa22 + 1) / kappa22 * rT**((kappa22 + 1) / kappa22)) / (rT**(2 / kappa22) - rT**((kappa22 + 1) / kappa22))"
delays:
  tau22r: t22r
  tau22: t22
  tau26: t26
  taukcr: tKr
  taukc: tK
gas_paths:                 # for the 10 % rule tau + tau' < 0.1/fmax
  gas_generator: [tau22, tau22r]
  gas_duct: [tau26]
  chamber: [taukc, taukcr]
variables:
  - G1o      # oxidizer inlet duct flow (pump inlet flange -> inducer)
  - pino     # oxidizer pressure at the inducer (cavity)
  - ppo      # oxidizer pump outlet pressure
  - G220     # oxidizer flow into the GG (= oxidizer pump flow: all oxidizer goes through the GG)
  - G1f      # fuel inlet duct flow
  - pinf     # fuel pressure at the inducer
  - Gpf      # fuel pump flow
  - ppf      # fuel pump (main stage) outlet pressure
  - Gfk      # fuel flow to the main chamber
  - pkf      # kick-stage outlet pressure
  - G222     # fuel flow into the GG
  - Areg     # regulator throttle area
  - n        # turbopump rotor speed
  - MT       # turbine torque
  - p22      # GG pressure
  - RT221    # work capacity of the GG combustion products at the GG entry (paper eq. 2)
  - RT22e    # work capacity at the GG exit / turbine inlet
  - Gm       # gas flow GG -> turbine (paper eq. 3)
  - p26      # gas duct pressure
  - RT26m    # work capacity after the first mixing stage of the duct
  - RT26e    # work capacity at the duct exit (chamber gas injector)
  - Ggk      # gas flow into the main chamber
  - pK       # main chamber pressure
  - RTK1     # work capacity of the chamber combustion products
  - RTKe     # work capacity at the nozzle entry
  - Gn       # nozzle flow
inputs: [p1o, p1f]         # oxidizer and fuel pump inlet flange pressures (paper's dP_1O, dP_1G)
equations:
  suction_o: "T1o * der(G1o) = p1o - pino - r1o * G1o"
  cavity_o: "Tco * der(pino) = G1o - G220"
  pump_o: "ppo = p1ob / ppob * (1 + kcav_o) * pino + (1 - p1ob / ppob) * (hn * n + hG * G220)"
  line_o: "Tdo * der(G220) + 2 * G220 = ppob / (ppob - p22b) * ppo - p22b / (ppob - p22b) * p22"
  suction_f: "T1f * der(G1f) = p1f - pinf - r1f * G1f"
  cavity_f: "Tcf * der(pinf) = G1f - Gpf"
  pump_f_flow: "Gpf = wfk * Gfk + wfg * G222"
  pump_f: "ppf = p1fb / ppfb * (1 + kcav_f) * pinf + (1 - p1fb / ppfb) * (hn * n + hG * Gpf)"
  line_fk: "Tdfk * der(Gfk) + 2 * Gfk = ppfb / (ppfb - pKb) * ppf - pKb / (ppfb - pKb) * pK"
  kick_pump: "pkf = ppfb / pkfb * ppf + (1 - ppfb / pkfb) * (hn * n + hG * G222)"
  # regulator throttle: its loss 2*(G - A) is dpregb of the line's pkfb - p22b
  line_fg: "Tdfg * der(G222) + 2 * G222 - 2 * dpregb / (pkfb - p22b) * Areg = pkfb / (pkfb - p22b) * pkf - p22b / (pkfb - p22b) * p22"
  regulator: "Treg * der(Areg) + Areg = -Kreg * G222"
  rotor: "Tr * der(n) = MT - mu_o * (mn * n + mG * G220) - mu_f * (mn * n + mG * Gpf) - mu_k * (mn * n + mG * G222)"
  # M_T = G L_ad eta / omega,  L_ad ~ RT f(piT),  eta = eta(u/c_ad),  u/c_ad ~ n / sqrt(L_ad)
  turbine_torque: "MT = Gm + (1 - 0.5 * eta_u) * (RT22e + a_pi * (p22 - p26)) - (1 - eta_u) * n"
  # paper eq. (1); its coefficient kappa RT/V is 1/theta22 with theta22 = tau'22/kappa22
  gg_pressure: "t22r / kappa22 * der(p22) = g220 * G220(t - tau22) + g222 * G222(t - tau22r) - Gm"
  # paper eq. (2), as printed: the fuel flow is delayed by tau'22
  gg_work: "RT221 = chi22 * (G220(t - tau22) - G222(t - tau22r))"
  gg_exit_temperature: "RT22e = RT221(t - tau22r)"
  # paper eq. (3): a_m1 = 1/2, a_m2 = -(1 + kpsi), a_m3 = kpsi
  turbine_flow: "Gm = (1 + kpsi) * p22 - kpsi * p26 - 0.5 * RT22e"
  duct_pressure: "t26 / kappa22 * der(p26) = Gm - Ggk"
  # temperature transport through the duct (delay tau26) and its dispersion (two mixing lags)
  duct_exit_temperature: "Tmix26 * der(RT26m) + RT26m = RT22e(t - tau26)"
  duct_mixing: "Tmix26 * der(RT26e) + RT26e = RT26m"
  # gas injector, incompressible orifice: G = sqrt(rho dp) with rho ~ p/RT
  gas_injector: "Ggk = 0.5 * (p26 - RT26e) + p26b / (2 * (p26b - pKb)) * p26 - pKb / (2 * (p26b - pKb)) * pK"
  # the gas burns at once, the liquid fuel after tau_kc
  chamber_pressure: "tKr / kappaK * der(pK) = wg * Ggk + wf * Gfk(t - taukc) - Gn"
  chamber_work: "RTK1 = chiK * (Ggk - Gfk(t - taukc)) + h26 * RT26e"
  chamber_exit_temperature: "RTKe = RTK1(t - taukcr)"
  nozzle: "Gn = pK - 0.5 * RTKe"
channels:
  W_D: {output: pK, input: p1o}     # chamber pressure / oxidizer pump inlet pressure
  W_DG: {output: pK, input: p1f}    # chamber pressure / fuel pump inlet pressure
selection: {fmax: 50, tolerance: 0.05}
