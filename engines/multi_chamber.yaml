# Feed lines - staged-combustion engine with one turbopump, two oxidizer-rich preburners and four
# main chambers (the layout of the RD-170 family), linearized.  13 delays, 15 delay links.
#
# Structure: oxidizer and fuel inlet ducts (pump inlet flange -> inducer) with cavitating
# inducers; one turbopump (oxidizer pump, fuel pump, fuel kick stage, one rotor); the oxidizer
# pump feeds both preburners A and B (all oxidizer goes through them); the kick stage feeds both
# preburners' fuel lines through one flow regulator on its common discharge; each preburner
# (paper eqs. 1-3, as in engines/staged_combustion.yaml) drives its own half of the turbine
# nozzle ring; the turbine exhaust manifold (one gas volume) feeds the gas injectors of four main
# chambers with choked nozzles; the fuel pump feeds the four chambers' cooling jackets and fuel
# injectors through four lines routed differently.  Each preburner and chamber has its conversion
# delay tau and residence delay tau'; the temperature wave from the turbine to the gas injectors
# has a transport delay tau26 (one manifold and two symmetric ducts: the branches' differences
# are neglected).  The chambers are one design with the scatter of manufacturing and routing:
# their delays differ by up to 20 % and their fuel-line inertances by up to 20 %.
# Every number below is ASSUMED (plausible for a large LOX/kerosene staged-combustion engine; the
# preburner and duct delays are of the size of the paper's, Khoryak & Dolgopolov 2017, section
# 4), with its plausible range in the comment.
#
# Every variable is a normalized deviation dx = (x - x_mean)/x_mean of its own mean value;
# pressures p (MPa mean values below), mass flows G, rotor speed n, torques M, work capacity
# RT = R*T of gas.  Time constants in seconds.
#
# Element equations (../shared/DOMAIN.md section 4; the same elements as staged_combustion.yaml):
#   inlet duct    T1 dG1/dt = p1 - p_in - r1 G1                    (inertance, friction)
#   cavity        Tc dp_in/dt = G1 - G_pump                        (cavitation compliance)
#   pump          p_out = (p1/p_out)(1 + kcav) p_in + (dP/p_out)(hn n + hG G)
#   line+injector T dG/dt + 2 G = (p_up/dP) p_up - (p_dn/dP) p_dn   (quadratic loss, dP = p_up - p_dn)
#   rotor         Tr dn/dt = M_T - sum mu_i M_pump_i
#   gas volume    theta dp/dt = sum w G_in(t - tau) - G_out,  theta = tau'/kappa (residence/kappa)
#   combustion    RT = chi (G_ox - G_fuel)(t - tau), transported to the exit: RT_e = RT(t - tau')
#   choked nozzle G = p - RT/2
#   mixing        Tmix dRT_out/dt + RT_out = RT_in                  (temperature-wave dispersion)
#   regulator     Treg dA/dt + A = -Kreg G
#
# Results (computed with the library: selector.roots.exact_roots(engine, 60) -- stable, count
# certified; delay-free generalized eigenvalues of (-(B + C S), D) continued by Newton as
# every delay grows from 0 (the method of tests/test_engines.py); selector.frequency.gain and
# gains_dropped on 5000 points of (0, 50] Hz; lambda = -delta f + j 2 pi f):
#   modes, exact (0 <= f <= 60 Hz, Re s >= -1200 1/s):
#     15.27 Hz delta 1.48  turbopump-preburner loop (both preburners in phase)
#     34.16 Hz delta 1.49  oxidizer inlet/cavitation
#     36.80 Hz delta 1.45  fuel inlet/cavitation
#     37.42 Hz delta 0.63  preburners A and B in antiphase (pA, pB, RTA, RTB opposite; the rotor
#                          and the manifold hardly move, so the turbopump does not damp it; the
#                          inputs excite it only through the A/B differences)
#      7.93 Hz delta 8.37, 42.20 Hz delta 5.60  delay-born (no delay-free oscillatory mode
#                          continues to them)
#      2.75 Hz delta 95.8, 4.11 Hz delta 206   heavily damped pairs
#     real -18.6, -208, -284, -299, -320, -349, -879, -911 1/s.
#     Stable (all Re s < 0, certified).  Above the band: 65.17 Hz delta 0.22 (regulator mode,
#     delay-born as well, lightly damped but stable); nothing else with Re s > -40 1/s up to 300 Hz.
#   modes, delays dropped: 11.55 Hz delta 12.9 (turbopump-preburner, continues to the 15.27 Hz
#     mode: +32 % in frequency, decrement / 8.7), 43.44 Hz delta 8.37 (preburner antiphase,
#     continues to 37.42 Hz delta 0.63: decrement / 13), 49.28 Hz delta 8.49 (reaches the real
#     axis at ~15 % of the delays), 34.09 Hz delta 1.53, 36.76 Hz delta 1.48 (the inlet modes
#     move by < 0.2 %); real -24.8, -58.2, -203, -259, -281, -299, -557, -1652 ... -1955 1/s.
#   gains on (0, 50] Hz: every |W| peaks at 15.9 Hz (W_D1, W_D3) or 16.7 Hz (W_DG1, W_DG4);
#     min/max = 0.185 (W_D1), 0.212 (W_DG1), 0.188 (W_D3), 0.200 (W_DG4), the minimum at 50 Hz
#     in each: no notches, the relative error is meaningful.  |W_D1| and |W_D3| differ by < 1.8 %
#     (the chambers are one design), |W_DG1| and |W_DG4| by < 5.4 %.
#   dropping all delays changes |W_D1| by up to 81 % and |W_DG1| by up to 48 % (at 16 Hz);
#     W_D3 81 %, W_DG4 49 %.  Dropping one delay alone: a preburner delay 28-56 % on every
#     channel, tau26 4-9 %, a chamber's tau_K 9-10 % (W_D) / 32-33 % (W_DG) on its own
#     chamber's channels and <= 3.3 % elsewhere, a chamber's tau'_K <= 1.5 % (chamber 2 has no
#     channel of its own: its delays reach the channels only through the manifold and the fuel
#     pump, <= 2.7 %).
#   10 % rule (tau + tau' < 0.1/fmax = 2 ms) fails for every gas path: preburner A 15.9 ms,
#     preburner B 15.6 ms, gas duct 30 ms, chambers 4.2, 4.1, 4.3, 4.3 ms.
#
# How the ASSUMED numbers were chosen: the single-preburner engine's (staged_combustion.yaml),
# scaled to two preburners of half the flow and four chambers of a quarter each, then the
# preburner injector pressure drops raised (oxidizer pump outlet 46 -> 54 MPa, kick stage
# 51 -> 54 MPa): with the smaller drops the antiphase preburner mode, which the turbopump does not
# damp, is unstable (38.1 Hz, decrement -0.04) -- the classical cure for chugging, a larger
# injector drop relative to the chamber pressure.
name: multi-chamber
description: >
  Feed lines - staged-combustion engine with one turbopump, two oxidizer-rich preburners (each
  driving half the turbine) and four main chambers fed from one turbine exhaust manifold:
  cavitating inlet ducts, pumps, kick stage with one preburner fuel flow regulator, rotor,
  preburners (paper eqs. 1-3), manifold with temperature-wave mixing, four chambers with choked
  nozzles and individual delays.  13 delays, coefficients assumed.
parameters:
  # --- delays (s), ASSUMED; the preburner and duct values of the size of the paper's -------
  tAr: 0.0049           # tau'_A: gas residence time in preburner A (5-12 ms)
  tA: 0.011             # tau_A: conversion time of the propellants in preburner A (5-15 ms)
  tBr: 0.0052           # tau'_B: preburner B, the same design (scatter of a few %)
  tB: 0.0104            # tau_B
  t26: 0.030            # tau26: temperature transport turbine -> gas injectors (10-35 ms)
  tK1r: 0.0019          # tau'_K1: gas residence time in chamber 1 (1.3-2.5 ms)
  tK1: 0.0023           # tau_K1: conversion time of the fuel in chamber 1 (0.5-5 ms)
  tK2r: 0.0020          # chamber 2
  tK2: 0.0021
  tK3r: 0.0018          # chamber 3
  tK3: 0.0025
  tK4r: 0.0021          # chamber 4
  tK4: 0.0022
  # --- steady state, MPa (ASSUMED) --------------------------------------------------------
  p1ob: 0.45            # oxidizer pump inlet (0.3-0.6)
  p1fb: 0.35            # fuel pump inlet (0.25-0.5)
  ppob: 54.0            # oxidizer pump outlet: the preburner oxidizer line + injector drop is
                        # 22 MPa (15-25 MPa); below ~48 MPa the antiphase preburner mode is unstable
  ppfb: 24.0            # fuel pump (main stage) outlet (20-30)
  pkfb: 54.0            # kick-stage outlet (fuel to the preburners, 50-60)
  p2b: 32.0             # both preburners (25-40)
  p26b: 19.0            # turbine exhaust manifold (17-22)
  pKb: 16.0             # main chambers (all four; 14-25)
  dpregb: 3.0           # pressure drop across the preburner fuel regulator (2-5)
  prb: "pkfb - dpregb"  # regulator outlet (the preburner fuel manifold)
  # --- gas properties (ASSUMED) -------------------------------------------------------------
  kappa2: 1.35          # adiabatic exponent of the oxidizer-rich preburner gas (1.3-1.4)
  kappaK: 1.2           # adiabatic exponent of the chamber gas (1.15-1.25)
  k2: 40.0              # preburner mixture ratio oxidizer/fuel (30-60)
  g20: "k2 / (1 + k2)"  # oxidizer share of the preburner inflow
  g22: "1 / (1 + k2)"   # fuel share of the preburner inflow
  chi2: -1.35           # d ln RT_2 / d ln k2 (oxidizer-rich: more oxidizer -> cooler gas; -0.8..-1.5)
  kmK: 2.6              # main chamber mixture ratio (2.4-2.8)
  wg: "(kmK + g22 / g20 * kmK) / (1 + kmK)"   # mass share of the preburner gas in a chamber's inflow
  wf: "1 - wg"          # mass share of the liquid fuel in a chamber's inflow
  chiK: -0.05           # d ln RT_K / d ln k_K: k_K = 2.6 is near the maximum of RT(k) of
                        # LOX/kerosene, so RT_K hardly depends on k_K (-0.2..0.1)
  T26b: 750.0           # preburner gas temperature, K (650-850)
  TKb: 3600.0           # chamber temperature, K (3400-3700)
  h26: "wg * T26b / TKb"    # enthalpy share of the preburner gas in the chamber products' RT
  # --- feed system (ASSUMED) -----------------------------------------------------------------
  # The inputs p1o, p1f are the pressures at the pump inlet flanges (the paper's dP_1O, dP_1G);
  # the tank feed lines are upstream and not part of the gains.  The inlet ducts are the
  # engine's own, flange -> inducer cavitation zone (T = L*G/(A*p1)).
  T1o: 0.005            # oxidizer inlet duct inertance time constant (3-10 ms)
  f_cav_o: 35.0         # oxidizer inlet duct - cavity natural frequency, Hz (20-50)
  Tco: "1 / ((2 * pi * f_cav_o)**2 * T1o)"   # cavitation compliance time constant
  r1o: 0.5              # oxidizer inlet duct + inducer inlet loss 2*dp/p1 (0.2-1)
  T1f: 0.005            # fuel inlet duct inertance time constant (3-10 ms)
  f_cav_f: 37.0         # fuel inlet duct - cavity natural frequency, Hz (20-50)
  Tcf: "1 / ((2 * pi * f_cav_f)**2 * T1f)"
  r1f: 0.5              # (0.2-1)
  kcav_o: 1.6           # d ln(pump head) / d ln(p_in) - 1 in the cavitating regime, oxidizer (0.5-3)
  kcav_f: 1.4           # the same, fuel (0.5-3)
  hn: 2.2               # d ln(pump head) / d ln n at constant flow (2-2.5)
  hG: -0.1              # d ln(pump head) / d ln G at constant speed (-0.5..0; flat H-Q at design)
  TdoA: 0.0030          # oxidizer pump -> preburner A injector line inertance L*G/(A*dP) (2-6 ms)
  TdoB: 0.0034          # the same to preburner B (routed around the turbopump: longer)
  Tdf1: 0.0078          # fuel pump -> cooling jacket -> injector of chamber 1, inertance (5-12 ms)
  Tdf2: 0.0084          # chamber 2
  Tdf3: 0.0074          # chamber 3
  Tdf4: 0.0089          # chamber 4 (longest routing)
  TdgA: 0.0055          # regulator -> preburner A fuel injector inertance (3-8 ms)
  TdgB: 0.0060          # regulator -> preburner B
  wfg: 0.084            # preburners' share of the fuel pump flow (0.05-0.1)
  wfk: "1 - wfg"        # chambers' share of the fuel pump flow (a quarter each)
  Treg: 0.0052          # preburner fuel flow regulator time constant (3-10 ms)
  Kreg: 45.0            # regulator gain: area deviation per flow deviation (stiff regulator, 10-60)
  # --- turbopump (ASSUMED) ---------------------------------------------------------------------
  Tr: 0.012             # rotor time constant J*omega/M (literature 11-34 ms)
  mu_o: 0.55            # oxidizer pump share of the turbine torque (0.45-0.6)
  mu_k: 0.06            # kick stage share (0.03-0.1)
  mu_f: "1 - mu_o - mu_k"   # fuel main stage share
  mn: "hn - 1"          # d ln M_pump / d ln n (torque = flow*head/speed)
  mG: "1 + hG"          # d ln M_pump / d ln G
  eta_u: 0.35           # d ln(turbine efficiency) / d ln(u/c_ad), below the optimum u/c (0.2-0.5)
  piT: "p2b / p26b"     # turbine pressure ratio
  epsT: "(kappa2 - 1) / kappa2"
  a_pi: "epsT * piT**(-epsT) / (1 - piT**(-epsT))"   # d ln L_ad / d ln piT (adiabatic work)
  rT: "1 / piT"
  # d ln G / d ln p_in - 1 of the (subcritical) turbine nozzle, from the flow function psi(rT):
  kpsi: "-0.5 * (2 / kappa2 * rT**(2 / kappa2) - (kappa2 + 1) / kappa2 * rT**((kappa2 + 1) / kappa2)) / (rT**(2 / kappa2) - rT**((kappa2 + 1) / kappa2))"
  # --- temperature (entropy) wave, turbine -> gas injectors (ASSUMED) ------------------------
  # tau26 is a pure transport delay (plug flow); turbulent mixing in the turbine blade rows and
  # the manifold disperses the wave: two mixing stages in series, each a first-order lag.
  Tmix26: 0.025         # time constant of each mixing stage (10-40 ms)
  # --- gas injectors (incompressible orifice G = sqrt(rho dp), rho ~ p/RT), per chamber -------
  ci: "p26b / (2 * (p26b - pKb))"   # d ln G / d ln p26 from dp
  cK: "pKb / (2 * (p26b - pKb))"    # -d ln G / d ln pK
  # --- chamber fuel lines: quadratic loss of the line + injector ----------------------------
  af: "ppfb / (ppfb - pKb)"
  bf: "pKb / (ppfb - pKb)"
delays:
  tauAr: tAr
  tauA: tA
  tauBr: tBr
  tauB: tB
  tau26: t26
  tauK1r: tK1r
  tauK1: tK1
  tauK2r: tK2r
  tauK2: tK2
  tauK3r: tK3r
  tauK3: tK3
  tauK4r: tK4r
  tauK4: tK4
gas_paths:                 # for the 10 % rule tau + tau' < 0.1/fmax
  preburner_A: [tauA, tauAr]
  preburner_B: [tauB, tauBr]
  gas_duct: [tau26]
  chamber_1: [tauK1, tauK1r]
  chamber_2: [tauK2, tauK2r]
  chamber_3: [tauK3, tauK3r]
  chamber_4: [tauK4, tauK4r]
variables:
  - G1o      # oxidizer inlet duct flow (pump inlet flange -> inducer)
  - pino     # oxidizer pressure at the inducer (cavity)
  - Gpo      # oxidizer pump flow
  - ppo      # oxidizer pump outlet pressure
  - GoA      # oxidizer flow into preburner A
  - GoB      # oxidizer flow into preburner B
  - G1f      # fuel inlet duct flow
  - pinf     # fuel pressure at the inducer
  - Gpf      # fuel pump flow
  - ppf      # fuel pump (main stage) outlet pressure
  - Gf1      # fuel flow to chamber 1
  - Gf2      # ... chamber 2
  - Gf3      # ... chamber 3
  - Gf4      # ... chamber 4
  - pkf      # kick-stage outlet pressure
  - Gk       # kick-stage flow (= the preburners' fuel)
  - pr       # regulator outlet pressure (preburner fuel manifold)
  - Areg     # regulator throttle area
  - GgA      # fuel flow into preburner A
  - GgB      # fuel flow into preburner B
  - n        # turbopump rotor speed
  - MT       # turbine torque
  - pA       # preburner A pressure
  - RTA1     # work capacity of preburner A's products at its entry (paper eq. 2)
  - RTAe     # work capacity at preburner A's exit (turbine inlet, its half of the nozzle ring)
  - GmA      # gas flow preburner A -> turbine (paper eq. 3)
  - pB       # preburner B
  - RTB1
  - RTBe
  - GmB
  - p26      # turbine exhaust manifold pressure
  - RTT      # work capacity of the mixed turbine exhaust
  - RT26m    # work capacity after the first mixing stage
  - RT26e    # work capacity at the gas injectors
  - Gi1      # gas flow into chamber 1
  - pK1      # chamber 1 pressure
  - RTK11    # work capacity of chamber 1's products
  - RTK1e    # work capacity at chamber 1's nozzle entry
  - Gn1      # chamber 1 nozzle flow
  - Gi2      # chamber 2
  - pK2
  - RTK21
  - RTK2e
  - Gn2
  - Gi3      # chamber 3
  - pK3
  - RTK31
  - RTK3e
  - Gn3
  - Gi4      # chamber 4
  - pK4
  - RTK41
  - RTK4e
  - Gn4
inputs: [p1o, p1f]         # oxidizer and fuel pump inlet flange pressures (paper's dP_1O, dP_1G)
equations:
  suction_o: "T1o * der(G1o) = p1o - pino - r1o * G1o"
  cavity_o: "Tco * der(pino) = G1o - Gpo"
  pump_o_flow: "Gpo = 0.5 * GoA + 0.5 * GoB"
  pump_o: "ppo = p1ob / ppob * (1 + kcav_o) * pino + (1 - p1ob / ppob) * (hn * n + hG * Gpo)"
  line_oA: "TdoA * der(GoA) + 2 * GoA = ppob / (ppob - p2b) * ppo - p2b / (ppob - p2b) * pA"
  line_oB: "TdoB * der(GoB) + 2 * GoB = ppob / (ppob - p2b) * ppo - p2b / (ppob - p2b) * pB"
  suction_f: "T1f * der(G1f) = p1f - pinf - r1f * G1f"
  cavity_f: "Tcf * der(pinf) = G1f - Gpf"
  pump_f_flow: "Gpf = wfk * 0.25 * (Gf1 + Gf2 + Gf3 + Gf4) + wfg * Gk"
  pump_f: "ppf = p1fb / ppfb * (1 + kcav_f) * pinf + (1 - p1fb / ppfb) * (hn * n + hG * Gpf)"
  line_f1: "Tdf1 * der(Gf1) + 2 * Gf1 = af * ppf - bf * pK1"
  line_f2: "Tdf2 * der(Gf2) + 2 * Gf2 = af * ppf - bf * pK2"
  line_f3: "Tdf3 * der(Gf3) + 2 * Gf3 = af * ppf - bf * pK3"
  line_f4: "Tdf4 * der(Gf4) + 2 * Gf4 = af * ppf - bf * pK4"
  kick_pump: "pkf = ppfb / pkfb * ppf + (1 - ppfb / pkfb) * (hn * n + hG * Gk)"
  kick_flow: "Gk = 0.5 * GgA + 0.5 * GgB"
  # regulator throttle on the common discharge: dp_reg ~ (G/A)^2, so d(dp_reg) = 2 (G - A)
  regulator_drop: "prb * pr = pkfb * pkf - 2 * dpregb * (Gk - Areg)"
  regulator: "Treg * der(Areg) + Areg = -Kreg * Gk"
  line_gA: "TdgA * der(GgA) + 2 * GgA = prb / (prb - p2b) * pr - p2b / (prb - p2b) * pA"
  line_gB: "TdgB * der(GgB) + 2 * GgB = prb / (prb - p2b) * pr - p2b / (prb - p2b) * pB"
  rotor: "Tr * der(n) = MT - mu_o * (mn * n + mG * Gpo) - mu_f * (mn * n + mG * Gpf) - mu_k * (mn * n + mG * Gk)"
  # M_T = G L_ad eta / omega, L_ad ~ RT f(piT), eta = eta(u/c_ad); each preburner half the flow
  turbine_torque: "MT = 0.5 * (GmA + GmB) + (1 - 0.5 * eta_u) * (RTT + a_pi * (0.5 * pA + 0.5 * pB - p26)) - (1 - eta_u) * n"
  # paper eqs. (1)-(3) for each preburner (oxidizer delayed by tau, fuel by tau', as printed)
  pb_A_pressure: "tAr / kappa2 * der(pA) = g20 * GoA(t - tauA) + g22 * GgA(t - tauAr) - GmA"
  pb_A_work: "RTA1 = chi2 * (GoA(t - tauA) - GgA(t - tauAr))"
  pb_A_exit_temperature: "RTAe = RTA1(t - tauAr)"
  turbine_flow_A: "GmA = (1 + kpsi) * pA - kpsi * p26 - 0.5 * RTAe"
  pb_B_pressure: "tBr / kappa2 * der(pB) = g20 * GoB(t - tauB) + g22 * GgB(t - tauBr) - GmB"
  pb_B_work: "RTB1 = chi2 * (GoB(t - tauB) - GgB(t - tauBr))"
  pb_B_exit_temperature: "RTBe = RTB1(t - tauBr)"
  turbine_flow_B: "GmB = (1 + kpsi) * pB - kpsi * p26 - 0.5 * RTBe"
  duct_pressure: "t26 / kappa2 * der(p26) = 0.5 * (GmA + GmB) - 0.25 * (Gi1 + Gi2 + Gi3 + Gi4)"
  turbine_exit_temperature: "RTT = 0.5 * (RTAe + RTBe)"
  # temperature transport to the gas injectors (delay tau26) and its dispersion (two lags)
  duct_exit_temperature: "Tmix26 * der(RT26m) + RT26m = RTT(t - tau26)"
  duct_mixing: "Tmix26 * der(RT26e) + RT26e = RT26m"
  # per chamber: the gas burns at once, the liquid fuel after tau_K; products leave after tau'_K
  gas_injector_1: "Gi1 = 0.5 * (p26 - RT26e) + ci * p26 - cK * pK1"
  chamber_1_pressure: "tK1r / kappaK * der(pK1) = wg * Gi1 + wf * Gf1(t - tauK1) - Gn1"
  chamber_1_work: "RTK11 = chiK * (Gi1 - Gf1(t - tauK1)) + h26 * RT26e"
  chamber_1_exit_temperature: "RTK1e = RTK11(t - tauK1r)"
  nozzle_1: "Gn1 = pK1 - 0.5 * RTK1e"
  gas_injector_2: "Gi2 = 0.5 * (p26 - RT26e) + ci * p26 - cK * pK2"
  chamber_2_pressure: "tK2r / kappaK * der(pK2) = wg * Gi2 + wf * Gf2(t - tauK2) - Gn2"
  chamber_2_work: "RTK21 = chiK * (Gi2 - Gf2(t - tauK2)) + h26 * RT26e"
  chamber_2_exit_temperature: "RTK2e = RTK21(t - tauK2r)"
  nozzle_2: "Gn2 = pK2 - 0.5 * RTK2e"
  gas_injector_3: "Gi3 = 0.5 * (p26 - RT26e) + ci * p26 - cK * pK3"
  chamber_3_pressure: "tK3r / kappaK * der(pK3) = wg * Gi3 + wf * Gf3(t - tauK3) - Gn3"
  chamber_3_work: "RTK31 = chiK * (Gi3 - Gf3(t - tauK3)) + h26 * RT26e"
  chamber_3_exit_temperature: "RTK3e = RTK31(t - tauK3r)"
  nozzle_3: "Gn3 = pK3 - 0.5 * RTK3e"
  gas_injector_4: "Gi4 = 0.5 * (p26 - RT26e) + ci * p26 - cK * pK4"
  chamber_4_pressure: "tK4r / kappaK * der(pK4) = wg * Gi4 + wf * Gf4(t - tauK4) - Gn4"
  chamber_4_work: "RTK41 = chiK * (Gi4 - Gf4(t - tauK4)) + h26 * RT26e"
  chamber_4_exit_temperature: "RTK4e = RTK41(t - tauK4r)"
  nozzle_4: "Gn4 = pK4 - 0.5 * RTK4e"
channels:
  W_D1: {output: pK1, input: p1o}     # chamber 1 pressure / oxidizer pump inlet pressure
  W_DG1: {output: pK1, input: p1f}    # chamber 1 pressure / fuel pump inlet pressure
  W_D3: {output: pK3, input: p1o}     # chamber 3 / oxidizer inlet
  W_DG4: {output: pK4, input: p1f}    # chamber 4 (longest fuel line) / fuel inlet
selection: {fmax: 50, tolerance: 0.05}
