# The gas generator (preburner) of an oxidizer-rich staged-combustion engine: paper eqs. (1)-(3)
# (Khoryak & Dolgopolov 2017, section 1), with a simple feed and simple downstream conditions.
#
# Feed: oxidizer and fuel injector flows driven by the supply pressures p1o, p1f (inputs) through
# lines with inertance and a quadratic loss.  Downstream: the turbine (paper eq. 3, subcritical
# nozzle, depends on the duct pressure p26), a gas duct volume and a choked exit nozzle.
# The delays are the paper's (tau22 = 0.011 s conversion, tau22r = tau'22 = 0.0049 s residence);
# every other number is ASSUMED.  Every variable is a normalized deviation dx = (x - x_mean)/x_mean.
#
# Results (exact model, computed with selector.roots.exact_roots / selector.frequency.gain;
# lambda = -delta f + j 2 pi f):
#   modes, exact: 32.0 Hz delta 1.14 (GG "chugging" loop: flow into the GG delayed by tau22 against
#     the injector pressure drop); real roots -74, -168, -699 1/s.  Stable.
#   modes, delays dropped: 32.5 Hz delta 13.9; real -72, -252 1/s.  The delays make the GG mode
#     lightly damped: it is the delays that matter here, not their size alone.
#   max relative modulus error | |Wa| - |We| | / |We| on (0, 50] Hz, same approximant for both
#     delays: none 79 % (W_GO) / 67 % (W_GF); P1,1 50 % / 66 %; T0,1 81 % / 75 %; P2,2 8 % / 8 %.
name: gas-generator
description: >
  Oxidizer-rich gas generator, paper eqs. (1)-(3), fed from fixed supply pressures through
  inertive lines, discharging through the turbine into a gas duct with a choked nozzle.
parameters:
  t22r: 0.0049          # tau'22: gas residence time in the GG, s (paper)
  t22: 0.011            # tau22: conversion time of the propellants, s (paper)
  kappa22: 1.35         # adiabatic exponent of the oxidizer-rich gas (ASSUMED)
  kRTV: "kappa22 / t22r"    # paper's kappa22 RT22 G22 / (V22 p22) = 1/theta22, 1/s
  k22: 40.0             # GG mixture ratio oxidizer/fuel (ASSUMED)
  g220: "k22 / (1 + k22)"   # oxidizer share of the GG inflow
  g222: "1 / (1 + k22)"     # fuel share
  chi22: -0.85          # d ln RT / d ln k22 (oxidizer-rich: ~ -(T - T_lox)/T for RT ~ 1/k); ASSUMED
  p1ob: 50.0            # oxidizer supply pressure, MPa (ASSUMED)
  p1fb: 50.0            # fuel supply pressure, MPa (ASSUMED)
  p22b: 32.0            # GG pressure, MPa (ASSUMED)
  p26b: 19.0            # duct pressure, MPa (ASSUMED); turbine pressure ratio p22b/p26b
  To: 0.012             # oxidizer line inertance time constant L*G/(A*dP), s (ASSUMED)
  Tf: 0.003             # fuel line inertance time constant, s (ASSUMED)
  rT: "p26b / p22b"     # turbine nozzle pressure ratio (subcritical)
  # d ln G / d ln p22 - 1 of the turbine nozzle from the flow function psi(rT):
  kpsi: "-0.5 * (2 / kappa22 * rT**(2 / kappa22) - (kappa22 + 1) / kappa22 * rT**((kappa22 + 1) / kappa22)) / (rT**(2 / kappa22) - rT**((kappa22 + 1) / kappa22))"
  t26: 0.02             # duct gas residence time, s (ASSUMED; its transport delay is neglected)
delays:
  tau22: t22
  tau22r: t22r
gas_paths:
  gas_generator: [tau22, tau22r]
variables:
  - G220     # oxidizer flow into the GG
  - G222     # fuel flow into the GG
  - p22      # GG pressure
  - RT221    # work capacity R*T of the combustion products (paper eq. 2)
  - Gm       # gas flow GG -> turbine (paper eq. 3)
  - p26      # duct pressure
  - G26      # duct exit nozzle flow
inputs: [p1o, p1f]     # oxidizer and fuel supply pressures
equations:
  # line + injector: dP = p1 - p22 = xi G^2 + L dG/dt, normalized by the mean dP
  ox_feed: "To * der(G220) + 2 * G220 = p1ob / (p1ob - p22b) * p1o - p22b / (p1ob - p22b) * p22"
  fuel_feed: "Tf * der(G222) + 2 * G222 = p1fb / (p1fb - p22b) * p1f - p22b / (p1fb - p22b) * p22"
  gg_pressure: "der(p22) = kRTV * (g220 * G220(t - tau22) + g222 * G222(t - tau22r) - Gm)"   # eq. (1)
  gg_work: "RT221 - chi22 * (G220(t - tau22) - G222(t - tau22r)) = 0"                          # eq. (2)
  # eq. (3): a_m1 = 1/2 (G ~ 1/sqrt(RT)), a_m2 = -(1 + kpsi), a_m3 = kpsi
  gg_outflow: "Gm + 0.5 * RT221(t - tau22r) - (1 + kpsi) * p22 + kpsi * p26 = 0"
  duct_pressure: "t26 / kappa22 * der(p26) = Gm - G26"
  duct_nozzle: "G26 = p26 - 0.5 * RT221(t - tau22r)"    # choked: G = p - RT/2
channels:
  W_GO: {output: p22, input: p1o}    # GG pressure / oxidizer supply pressure
  W_GF: {output: p22, input: p1f}    # GG pressure / fuel supply pressure
selection: {fmax: 50, tolerance: 0.05}
