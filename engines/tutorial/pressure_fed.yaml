# A pressure-fed bipropellant engine: the worked example of docs/tutorial.md.
#
# Gas-pressurized tanks feed the oxidizer through a long line and an injector manifold, the
# fuel through a short line; both burn in one chamber that discharges through a choked nozzle.
# Every variable is a normalized deviation dx = (x - x_mean) / x_mean; the inputs are the tank
# pressures.  Every number below is ASSUMED (order-of-magnitude values for a ~50 kN engine).
#
# Assumptions:
#  - liquid lines: lumped inertance + quadratic loss (no acoustics; fine well below the first
#    organ-pipe mode of the line, several hundred Hz for lines of a few metres);
#  - the oxidizer manifold has a compliance (a lumped capacitance; 3 ms is more than a manifold
#    full of liquid gives: it stands for trapped gas or soft walls); the fuel side has none;
#  - combustion: propellant injected at t burns at t + tau (a pure conversion delay, Crocco's
#    time lag), tau_o for the oxidizer, tau_f for the fuel;
#  - the chamber stores gas at a nearly constant RT (the dRT/dt term of the storage is
#    neglected); RT of the gas follows the mixture ratio of what burns now;
#  - the throat sees the gas made tau_r earlier (transport through the chamber).
name: pressure-fed
description: >
  Pressure-fed bipropellant engine: oxidizer line + compliant manifold + injector, fuel line +
  injector, combustion chamber with conversion delays and a choked nozzle (tutorial example).
parameters:
  pcb: 2.0              # chamber pressure, MPa
  ptob: 3.0             # oxidizer tank pressure, MPa
  pmob: 2.6             # oxidizer manifold pressure, MPa: line drop 0.4, injector drop 0.6
  ptfb: 3.0             # fuel tank pressure, MPa: line + injector drop 1.0
  Tlo: 0.020            # oxidizer line inertance time L*G/dP_line, s
  Tmo: 0.003            # oxidizer manifold compliance time C*p_m/G, s
  Tlf: 0.010            # fuel line inertance time, s
  km: 2.5               # mixture ratio oxidizer / fuel
  gO: "km / (1 + km)"   # oxidizer share of the flow burnt
  gF: "1 / (1 + km)"    # fuel share
  chi: 0.25             # d ln RT / d ln km at the operating point (fuel-rich side)
  theta: 0.002          # gas residence time of the chamber, s
delays:
  tau_o: 0.0025         # oxidizer conversion time, s
  tau_f: 0.0015         # fuel conversion time, s
  tau_r: 0.0015         # gas transport time injector face -> throat, s
gas_paths:
  chamber: [tau_o, tau_r]
variables:
  - Go                  # oxidizer line flow
  - pmo                 # oxidizer manifold pressure
  - Goi                 # oxidizer injector flow
  - Gf                  # fuel flow (line = injector)
  - pc                  # chamber pressure
  - RT                  # work capacity of the combustion products
  - Gn                  # nozzle flow
inputs: [pto, ptf]      # tank pressures
equations:
  # pt - pm = xi G^2 + L dG/dt, divided by the mean line drop
  ox_line: "Tlo * der(Go) + 2 * Go = ptob / (ptob - pmob) * pto - pmob / (ptob - pmob) * pmo"
  ox_manifold: "Tmo * der(pmo) = Go - Goi"
  # pm - pc = xi G^2, divided by the mean injector drop
  ox_injector: "2 * Goi = pmob / (pmob - pcb) * pmo - pcb / (pmob - pcb) * pc"
  fuel_feed: "Tlf * der(Gf) + 2 * Gf = ptfb / (ptfb - pcb) * ptf - pcb / (ptfb - pcb) * pc"
  chamber: "theta * der(pc) = gO * Goi(t - tau_o) + gF * Gf(t - tau_f) - Gn"
  mixture: "RT = chi * (Goi(t - tau_o) - Gf(t - tau_f))"
  nozzle: "Gn = pc - 0.5 * RT(t - tau_r)"     # choked: G ~ p / sqrt(RT)
channels:
  W_PO: {output: pc, input: pto}     # chamber pressure / oxidizer tank pressure
  W_PF: {output: pc, input: ptf}     # chamber pressure / fuel tank pressure
selection: {fmax: 200, tolerance: 0.05}
