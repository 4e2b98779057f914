"""Synthetic staged-combustion engines with 2..40 delays, for benchmarks and property tests.

The engine with ``k`` delays is built from a fixed sequence of *units*, one per delay, each with
its own random draws (``numpy.random.default_rng([seed, unit, attempt])``), so that for one
seed the engines form a **nested** family: the engine with ``k + 1`` delays has every variable,
equation, delay (same value), link and channel of the engine with ``k`` delays, and one more
delay.  The structure is that of ``engines/staged_combustion.yaml`` and
``engines/multi_chamber.yaml`` (the element equations of ../shared/DOMAIN.md section 4):

* the skeleton: oxidizer and fuel inlet ducts with cavitating inducers (inputs ``p1o``, ``p1f``),
  oxidizer pump, fuel pump, kick stage with the preburner fuel flow regulator, one turbopump
  rotor, the turbine and its exhaust manifold (a gas volume); preburner ``P1``, gas duct ``D1``
  (temperature transport and two mixing lags) and main chamber ``K1``;
* delays 1, 2: ``P1``'s conversion delay ``tauP1`` (oxidizer flow) and residence delay
  ``tauP1r`` (fuel flow and the products' temperature wave, paper eqs. 1-3);
* delays 3, 4, 5: ``D1``'s transport ``tauD1``, ``K1``'s conversion ``tauK1`` (fuel flow) and
  residence ``tauK1r`` (temperature wave to the nozzle);
* then, cyclically (7 delays a cycle): a new chamber on a new duct (its conversion delay), its
  residence delay, the new duct's transport delay, a second chamber on that duct (conversion),
  its residence delay, a new preburner (conversion), its residence delay.

A device enters with its first delay; its later delays are *undelayed* until their unit comes
(``RTe = RT`` instead of ``RTe = RT(t - tau')``), so when delay ``k + 1`` is a later delay of a
device already present, the engine with ``k`` delays is exactly the engine with ``k + 1``
delays with that delay set to zero.  When delay ``k + 1`` brings a new device, the new device's
equations are added and the flow shares at the junctions it joins (oxidizer and kick-stage
flows, turbine inflow, manifold outflow, fuel pump flow) are renormalized over the devices
present; every other coefficient stays.

Channels: ``W_D1`` = ``pK1 / p1o``, ``W_DG1`` = ``pK1 / p1f`` and, once the second chamber
exists (``k >= 6``), ``W_DG2`` = ``pK2 / p1f`` (named after that chamber); ``selection:
{fmax, tolerance}``; gas paths per device for the 10 % rule.

Acceptance (``check=True``, the default) -- :func:`is_accepted`: (1) no notch deeper than 20 dB
and no gain 40 dB below its maximum on ``(0, fmax]`` for every channel; (2) no root with
``Re s >= -0.1 fmax`` (in-band modes have decrements above 0.1), proven by the argument
principle on a box that contains every such root (:func:`selector.analysis.roots.root_bound`,
:func:`selector.analysis.roots.count_in_box`, on the :func:`condensed` engine, which has the same roots
and about 40 % fewer variables).  The engines with 2, 3, ..., k delays are checked in turn; when
one fails, only its newest unit is re-drawn (attempt 1, 2, ...: up to 12 for a unit that
creates a device, 3 for a later delay of a device) and, if no draw is accepted, that unit is
skipped (the next one of the sequence takes its place; its device's later delays are skipped
with it), so earlier engines never change and the family stays nested.  The chain of draws
depends only on ``(seed, fmax)`` and is cached per process: a scaling study over ``k = 2..40``
checks each engine once.  :func:`draws` tells which units were re-drawn or skipped.

Cost (measured on 2 cores shared with other work, load 4-6): the text of an engine takes 1-6
ms, parsing it 40 ms (k = 5) to 0.15 s (k = 40); one acceptance test 0.3 s (k = 5 to 13),
2.4 s (k = 27), 2-8 s (k = 40; 77 condensed variables, 46 links).  The first
``synthetic_engine(40, seed)`` of a process checks every prefix: 60-100 s for seeds 0-3; later
calls for that seed cost only the text and the parse.  ``check=False`` skips every test:
attempt 0 for each unit, no skips -- the same engine whenever :func:`draws` shows no re-draw
and no skip (seeds 0-3 up to k = 40, and seeds 0-7 up to k = 13, needed none).

Every number is an assumption, drawn uniformly in a plausible range that the generated file
states in the number's comment.

Examples
--------
>>> from synthetic import synthetic_engine
>>> e = synthetic_engine(5, seed=1)
>>> len(e.delays), e.n_links
(5, 6)
>>> sorted(e.channels)
['W_D1', 'W_DG1']
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from selector.analysis.frequency import gains
from selector.analysis.roots import count_in_box, root_bound
from selector.errors import InputError, NumericalError
from selector.model import Engine, parse_engine

__all__ = ["synthetic_yaml", "synthetic_engine", "units", "Unit", "Draw", "draws", "is_accepted",
           "condensed", "notch_depth", "K_MIN", "K_MAX"]

K_MIN, K_MAX = 2, 40
_MAX_ATTEMPTS = 40
_NOTCH = 0.1                   # no notch deeper than 20 dB (notch_depth)
_FLOOR = 0.01                  # and no |W| 40 dB below its maximum on (0, fmax]
_MARGIN = 0.1                  # roots must have Re s < -_MARGIN * fmax


@dataclass(frozen=True)
class Unit:
    """One step of the nested sequence: the delay it adds and the devices it creates.

    Attributes
    ----------
    delay : str
        Name of the new delay (``tauP2``, ``tauK3r``, ``tauD2`` ...).
    role : str
        ``conversion``, ``residence`` or ``transport``.
    device : str
        The device the delay belongs to (``P2``, ``K3``, ``D2``).
    creates : tuple of str
        Devices that enter with this unit (the skeleton's ``P1, D1, K1`` with unit 1).
    """

    delay: str
    role: str
    device: str
    creates: tuple[str, ...] = ()


def units(k: int) -> tuple[Unit, ...]:
    """The first ``k`` units of the sequence (see the module docstring).

    Examples
    --------
    >>> [u.delay for u in units(9)]
    ['tauP1', 'tauP1r', 'tauD1', 'tauK1', 'tauK1r', 'tauK2', 'tauK2r', 'tauD2', 'tauK3']
    >>> units(6)[-1].creates
    ('D2', 'K2')
    """
    seq = [Unit("tauP1", "conversion", "P1", ("P1", "D1", "K1")),
           Unit("tauP1r", "residence", "P1"), Unit("tauD1", "transport", "D1"),
           Unit("tauK1", "conversion", "K1"), Unit("tauK1r", "residence", "K1")]
    c = 0
    while len(seq) < k:
        a, b, d = f"K{2 + 2 * c}", f"K{3 + 2 * c}", f"{2 + c}"
        seq += [Unit(f"tau{a}", "conversion", a, (f"D{d}", a)),
                Unit(f"tau{a}r", "residence", a), Unit(f"tauD{d}", "transport", f"D{d}"),
                Unit(f"tau{b}", "conversion", b, (b,)), Unit(f"tau{b}r", "residence", b),
                Unit(f"tauP{d}", "conversion", f"P{d}", (f"P{d}",)),
                Unit(f"tauP{d}r", "residence", f"P{d}")]
        c += 1
    return tuple(seq[:k])


# --- random draws ------------------------------------------------------------------------------
def _u(rng, lo, hi):
    return float(rng.uniform(lo, hi))


@dataclass(frozen=True)
class _Device:
    """One preburner ``P``, chamber ``K`` or duct ``D``: its own parameters (name -> (value,
    comment)) and, for a chamber, the duct that feeds it."""

    kind: str
    index: int
    duct: int
    p: dict


def _skeleton(rng) -> dict:
    """The skeleton's parameters (steady state in MPa, time constants in s); every one ASSUMED."""
    p = {}
    put = lambda name, value, comment: p.__setitem__(name, (value, comment))
    put("p1ob", _u(rng, 0.3, 0.6), "oxidizer pump inlet pressure, MPa (0.3-0.6)")
    put("p1fb", _u(rng, 0.25, 0.5), "fuel pump inlet pressure, MPa (0.25-0.5)")
    put("p2b", _u(rng, 28.0, 36.0), "preburner pressure, MPa (28-36)")
    put("piT", _u(rng, 1.5, 1.9), "turbine pressure ratio (1.5-1.9)")
    pm = p["p2b"][0] / p["piT"][0]
    put("pmb", pm, "turbine exhaust manifold pressure, MPa (p2b / piT)")
    put("pKb", pm - _u(rng, 2.5, 4.0), "main chamber pressure, MPa (gas injector drop 2.5-4)")
    put("ppob", p["p2b"][0] + _u(rng, 18.0, 24.0),
        "oxidizer pump outlet, MPa (preburner oxidizer line + injector drop 18-24)")
    put("ppfb", p["pKb"][0] + _u(rng, 6.0, 10.0), "fuel pump outlet, MPa (chamber fuel drop 6-10)")
    put("dpregb", _u(rng, 2.0, 4.0), "preburner fuel regulator drop, MPa (2-4)")
    put("prb", p["p2b"][0] + _u(rng, 17.0, 22.0),
        "regulator outlet, MPa (preburner fuel line + injector drop 17-22)")
    put("pkfb", p["prb"][0] + p["dpregb"][0], "kick-stage outlet, MPa (prb + dpregb)")
    put("kappa2", _u(rng, 1.3, 1.4), "adiabatic exponent of the preburner gas (1.3-1.4)")
    put("kappaK", _u(rng, 1.15, 1.25), "adiabatic exponent of the chamber gas (1.15-1.25)")
    put("k2", _u(rng, 30.0, 60.0), "preburner mixture ratio (30-60)")
    put("kmK", _u(rng, 2.4, 2.8), "chamber mixture ratio (2.4-2.8)")
    put("chiK", _u(rng, -0.15, 0.05),
        "d ln RT_K / d ln k_K near the maximum of RT(k) (-0.15..0.05)")
    put("T2b", _u(rng, 650.0, 850.0), "preburner gas temperature, K (650-850)")
    put("TKb", _u(rng, 3400.0, 3700.0), "chamber temperature, K (3400-3700)")
    put("T1o", _u(rng, 0.003, 0.008), "oxidizer inlet duct inertance time constant, s (3-8 ms)")
    put("f_cav_o", _u(rng, 30.0, 45.0), "oxidizer inlet duct - cavity frequency, Hz (30-45)")
    put("r1o", _u(rng, 0.3, 0.8), "oxidizer inlet duct loss 2 dp / p1 (0.3-0.8)")
    put("T1f", _u(rng, 0.003, 0.008), "fuel inlet duct inertance time constant, s (3-8 ms)")
    put("f_cav_f", _u(rng, 30.0, 45.0), "fuel inlet duct - cavity frequency, Hz (30-45)")
    put("r1f", _u(rng, 0.3, 0.8), "fuel inlet duct loss (0.3-0.8)")
    put("kcav_o", _u(rng, 0.8, 2.0),
        "d ln(head) / d ln(p_in) - 1, cavitating oxidizer inducer (0.8-2)")
    put("kcav_f", _u(rng, 0.8, 2.0), "the same, fuel (0.8-2)")
    put("hn", _u(rng, 2.0, 2.5), "d ln(head) / d ln n (2-2.5)")
    put("hG", _u(rng, -0.3, 0.0), "d ln(head) / d ln G (-0.3..0)")
    put("wfg", _u(rng, 0.05, 0.1), "preburners' share of the fuel pump flow (0.05-0.1)")
    put("Treg", _u(rng, 0.003, 0.008), "regulator time constant, s (3-8 ms)")
    put("Kreg", _u(rng, 15.0, 50.0), "regulator gain (15-50)")
    put("Tr", _u(rng, 0.011, 0.025), "rotor time constant J omega / M, s (11-25 ms)")
    put("mu_o", _u(rng, 0.45, 0.6), "oxidizer pump share of the turbine torque (0.45-0.6)")
    put("mu_k", _u(rng, 0.03, 0.08), "kick stage share (0.03-0.08)")
    put("eta_u", _u(rng, 0.2, 0.45), "d ln(turbine efficiency) / d ln(u/c) (0.2-0.45)")
    put("chi2", _u(rng, -1.5, -0.9), "d ln RT_P / d ln k2, oxidizer-rich (-1.5..-0.9)")
    put("tm", _u(rng, 0.010, 0.030), "manifold fill time kappa theta, s (10-30 ms)")
    return p


def _device(kind: str, index: int, duct: int, rng) -> _Device:
    """A new preburner, chamber or duct (its first delay's unit draws it)."""
    p = {}
    put = lambda name, value, comment: p.__setitem__(f"{name}_{kind}{index}", (value, comment))
    if kind == "P":
        put("w", _u(rng, 0.8, 1.2), "raw flow weight (shares are renormalized)")
        put("Tdo", _u(rng, 0.002, 0.005), "oxidizer line inertance, s (2-5 ms)")
        put("Tdg", _u(rng, 0.003, 0.008), "fuel line inertance, s (3-8 ms)")
        put("tr", _u(rng, 0.004, 0.008), "fill time kappa theta, s (4-8 ms)")
        put("chi", _u(rng, 0.9, 1.1), "factor on chi2 (0.9-1.1)")
    elif kind == "K":
        put("w", _u(rng, 0.8, 1.2), "raw flow weight (shares are renormalized)")
        put("Tdf", _u(rng, 0.005, 0.012), "fuel line (cooling jacket) inertance, s (5-12 ms)")
        put("tr", _u(rng, 0.0013, 0.0026), "fill time kappa theta, s (1.3-2.6 ms)")
    else:
        put("Tm1", _u(rng, 0.010, 0.030), "first mixing lag, s (10-30 ms)")
        put("Tm2", _u(rng, 0.010, 0.030), "second mixing lag, s (10-30 ms)")
    return _Device(kind, index, duct, p)


#: (device kind, role) -> range of the delay drawn by its unit, and its comment
_DELAY_RANGES = {
    ("P", "conversion"): (0.006, 0.014, "conversion delay of the propellants, s (6-14 ms)"),
    ("P", "residence"): (0.85, 1.2, "residence delay, s (0.85-1.2 x the fill time)"),
    ("K", "conversion"): (0.0008, 0.004, "conversion delay of the fuel, s (0.8-4 ms)"),
    ("K", "residence"): (0.85, 1.2, "residence delay, s (0.85-1.2 x the fill time)"),
    ("D", "transport"): (0.010, 0.035, "temperature transport delay, s (10-35 ms)"),
}


@dataclass(frozen=True)
class _Plan:
    """Devices and delays of the engine with ``k`` delays (before rendering)."""

    skeleton: dict
    devices: tuple          # of _Device, in creation order
    delays: dict            # delay name -> (value, comment)


@dataclass(frozen=True)
class Draw:
    """One delay of a synthetic engine: the unit that added it and the attempt it drew with.

    Attributes
    ----------
    unit : Unit
    number : int
        1-based position of the unit in the master sequence :func:`units` (its random stream is
        ``default_rng([seed, number, attempt])``).
    attempt : int
        0 unless the acceptance test re-drew the unit.
    """

    unit: Unit
    number: int
    attempt: int = 0


def _plan(draws: tuple[Draw, ...], seed: int) -> _Plan:
    """Apply the units of ``draws`` in order."""
    skeleton, devices, delays = None, {}, {}
    for d in draws:
        unit = d.unit
        rng = np.random.default_rng([seed, d.number, d.attempt])
        if d.number == 1:
            skeleton = _skeleton(rng)
        for name in unit.creates:
            # a chamber is fed by the newest duct
            duct = max((x.index for x in devices.values() if x.kind == "D"), default=0)
            devices[name] = _device(name[0], int(name[1:]), duct, rng)
        lo, hi, what = _DELAY_RANGES[unit.device[0], unit.role]
        value = _u(rng, lo, hi)
        if unit.role == "residence":
            # the plug-flow transport time is the mixed volume's fill time times 0.85-1.2
            value *= devices[unit.device].p[f"tr_{unit.device}"][0]
        delays[unit.delay] = (value, f"{unit.device} {what}")
    return _Plan(skeleton, tuple(devices.values()), delays)


# --- rendering ---------------------------------------------------------------------------------
def _num(x: float) -> str:
    return f"{x:.6g}"


def _render(k: int, seed: int, plan: _Plan, fmax: float, tolerance: float) -> str:
    P = [d for d in plan.devices if d.kind == "P"]
    K = [d for d in plan.devices if d.kind == "K"]
    D = [d for d in plan.devices if d.kind == "D"]
    has = plan.delays.__contains__
    sP = np.array([d.p[f"w_P{d.index}"][0] for d in P])
    sK = np.array([d.p[f"w_K{d.index}"][0] for d in K])
    sP, sK = sP / sP.sum(), sK / sK.sum()
    out = [f"# Synthetic staged-combustion engine: {k} delays, seed {seed} (tests/synthetic.py).",
           f"# {len(P)} preburner(s), {len(D)} gas duct(s), {len(K)} main chamber(s), one turbopump.",
           "# Every number is ASSUMED, drawn in the plausible range given in its comment.",
           f"name: synthetic-k{k}-s{seed}",
           "description: >",
           f"  Synthetic staged-combustion engine with {k} delays (seed {seed}), generated by",
           "  tests/synthetic.py; nested in k for one seed.",
           "parameters:"]
    for name, (value, comment) in plan.skeleton.items():
        out.append(f"  {name}: {_num(value)}    # {comment}")
    derived = {
        "Tco": "1 / ((2 * pi * f_cav_o)**2 * T1o)", "Tcf": "1 / ((2 * pi * f_cav_f)**2 * T1f)",
        "g20": "k2 / (1 + k2)", "g22": "1 / (1 + k2)",
        "wg": "(kmK + g22 / g20 * kmK) / (1 + kmK)", "wf": "1 - wg",
        "h2": "wg * T2b / TKb", "wfk": "1 - wfg", "mu_f": "1 - mu_o - mu_k",
        "mn": "hn - 1", "mG": "1 + hG", "epsT": "(kappa2 - 1) / kappa2",
        "a_pi": "epsT * piT**(-epsT) / (1 - piT**(-epsT))", "rT": "1 / piT",
        "kpsi": "-0.5 * (2 / kappa2 * rT**(2 / kappa2) - (kappa2 + 1) / kappa2 * "
                "rT**((kappa2 + 1) / kappa2)) / (rT**(2 / kappa2) - rT**((kappa2 + 1) / kappa2))",
        "ao": "ppob / (ppob - p2b)", "bo": "p2b / (ppob - p2b)",
        "ag": "prb / (prb - p2b)", "bg": "p2b / (prb - p2b)",
        "af": "ppfb / (ppfb - pKb)", "bf": "pKb / (ppfb - pKb)",
        "ci": "pmb / (2 * (pmb - pKb))", "cK": "pKb / (2 * (pmb - pKb))",
    }
    for name, expr in derived.items():
        out.append(f'  {name}: "{expr}"')
    for d in plan.devices:
        for name, (value, comment) in d.p.items():
            out.append(f"  {name}: {_num(value)}    # {d.kind}{d.index}: {comment}")
    for d, s in zip(P, sP):
        out.append(f"  s_P{d.index}: {_num(s)}    # P{d.index}: flow share (renormalized)")
    for d, s in zip(K, sK):
        out.append(f"  s_K{d.index}: {_num(s)}    # K{d.index}: flow share (renormalized)")
    out.append("delays:")
    for name, (value, comment) in plan.delays.items():
        out.append(f"  {name}: {_num(value)}    # {comment}")
    out.append("gas_paths:")
    for d in plan.devices:
        names = [n for n in (f"tau{d.kind}{d.index}", f"tau{d.kind}{d.index}r") if has(n)]
        if names:
            out.append(f"  {d.kind}{d.index}: [{', '.join(names)}]")

    variables = ["G1o", "pino", "Gpo", "ppo", "G1f", "pinf", "Gpf", "ppf", "pkf", "Gk", "pr",
                 "Areg", "n", "MT", "RTT", "pm"]
    eqs = {}
    lag = lambda var, delay: f"{var}(t - {delay})" if has(delay) else var
    shareP = lambda fmt: " + ".join(f"s_P{d.index} * {fmt.format(i=d.index)}" for d in P)
    shareK = lambda fmt: " + ".join(f"s_K{d.index} * {fmt.format(i=d.index)}" for d in K)
    eqs["suction_o"] = "T1o * der(G1o) = p1o - pino - r1o * G1o"
    eqs["cavity_o"] = "Tco * der(pino) = G1o - Gpo"
    eqs["pump_o_flow"] = f"Gpo = {shareP('GoP{i}')}"
    eqs["pump_o"] = "ppo = p1ob / ppob * (1 + kcav_o) * pino + (1 - p1ob / ppob) * (hn * n + hG * Gpo)"
    eqs["suction_f"] = "T1f * der(G1f) = p1f - pinf - r1f * G1f"
    eqs["cavity_f"] = "Tcf * der(pinf) = G1f - Gpf"
    eqs["pump_f_flow"] = f"Gpf = wfk * ({shareK('GfK{i}')}) + wfg * Gk"
    eqs["pump_f"] = "ppf = p1fb / ppfb * (1 + kcav_f) * pinf + (1 - p1fb / ppfb) * (hn * n + hG * Gpf)"
    eqs["kick_pump"] = "pkf = ppfb / pkfb * ppf + (1 - ppfb / pkfb) * (hn * n + hG * Gk)"
    eqs["kick_flow"] = f"Gk = {shareP('GgP{i}')}"
    eqs["regulator_drop"] = "prb * pr = pkfb * pkf - 2 * dpregb * (Gk - Areg)"
    eqs["regulator"] = "Treg * der(Areg) + Areg = -Kreg * Gk"
    eqs["rotor"] = ("Tr * der(n) = MT - mu_o * (mn * n + mG * Gpo) - mu_f * (mn * n + mG * Gpf)"
                    " - mu_k * (mn * n + mG * Gk)")
    eqs["turbine_torque"] = (f"MT = {shareP('GmP{i}')} + (1 - 0.5 * eta_u) * (RTT + a_pi * "
                             f"({shareP('pP{i}')} - pm)) - (1 - eta_u) * n")
    eqs["turbine_exit_temperature"] = f"RTT = {shareP('RTP{i}e')}"
    eqs["manifold_pressure"] = f"tm / kappa2 * der(pm) = {shareP('GmP{i}')} - ({shareK('GiK{i}')})"
    for d in plan.devices:
        i = d.index
        if d.kind == "P":
            variables += [f"GoP{i}", f"GgP{i}", f"pP{i}", f"RTP{i}a", f"RTP{i}e", f"GmP{i}"]
            go, gg = lag(f"GoP{i}", f"tauP{i}"), lag(f"GgP{i}", f"tauP{i}r")
            eqs[f"line_o_P{i}"] = f"Tdo_P{i} * der(GoP{i}) + 2 * GoP{i} = ao * ppo - bo * pP{i}"
            eqs[f"line_g_P{i}"] = f"Tdg_P{i} * der(GgP{i}) + 2 * GgP{i} = ag * pr - bg * pP{i}"
            eqs[f"P{i}_pressure"] = f"tr_P{i} / kappa2 * der(pP{i}) = g20 * {go} + g22 * {gg} - GmP{i}"
            eqs[f"P{i}_work"] = f"RTP{i}a = chi_P{i} * chi2 * ({go} - {gg})"
            eqs[f"P{i}_exit_temperature"] = f"RTP{i}e = {lag(f'RTP{i}a', f'tauP{i}r')}"
            eqs[f"P{i}_turbine_flow"] = f"GmP{i} = (1 + kpsi) * pP{i} - kpsi * pm - 0.5 * RTP{i}e"
        elif d.kind == "D":
            variables += [f"RTD{i}m", f"RTD{i}e"]
            eqs[f"D{i}_transport"] = f"Tm1_D{i} * der(RTD{i}m) + RTD{i}m = {lag('RTT', f'tauD{i}')}"
            eqs[f"D{i}_mixing"] = f"Tm2_D{i} * der(RTD{i}e) + RTD{i}e = RTD{i}m"
        else:
            variables += [f"GfK{i}", f"GiK{i}", f"pK{i}", f"RTK{i}a", f"RTK{i}e", f"GnK{i}"]
            gf, rt = lag(f"GfK{i}", f"tauK{i}"), f"RTD{d.duct}e"
            eqs[f"line_f_K{i}"] = f"Tdf_K{i} * der(GfK{i}) + 2 * GfK{i} = af * ppf - bf * pK{i}"
            eqs[f"K{i}_gas_injector"] = f"GiK{i} = 0.5 * (pm - {rt}) + ci * pm - cK * pK{i}"
            eqs[f"K{i}_pressure"] = f"tr_K{i} / kappaK * der(pK{i}) = wg * GiK{i} + wf * {gf} - GnK{i}"
            eqs[f"K{i}_work"] = f"RTK{i}a = chiK * (GiK{i} - {gf}) + h2 * {rt}"
            eqs[f"K{i}_exit_temperature"] = f"RTK{i}e = {lag(f'RTK{i}a', f'tauK{i}r')}"
            eqs[f"K{i}_nozzle"] = f"GnK{i} = pK{i} - 0.5 * RTK{i}e"
    out.append("variables: [" + ", ".join(variables) + "]")
    out.append("inputs: [p1o, p1f]")
    out.append("equations:")
    out += [f'  {name}: "{eq}"' for name, eq in eqs.items()]
    out.append("channels:")
    out.append("  W_D1: {output: pK1, input: p1o}")
    out.append("  W_DG1: {output: pK1, input: p1f}")
    if len(K) >= 2:                  # the second chamber (K2 unless its unit was skipped)
        out.append(f"  W_DG{K[1].index}: {{output: pK{K[1].index}, input: p1f}}")
    out.append(f"selection: {{fmax: {_num(fmax)}, tolerance: {_num(tolerance)}}}")
    return "\n".join(out) + "\n"


# --- acceptance --------------------------------------------------------------------------------
def condensed(engine: Engine) -> Engine:
    """The engine with its undelayed algebraic variables eliminated; the same roots.

    Variable ``i`` is eliminated with equation ``i`` when equation ``i`` has no derivative, no
    equation has ``der(x_i)`` and ``x_i`` is not delayed (the synthetic engines define variable
    ``i`` by equation ``i``).  With ``a`` the eliminated and ``r`` the kept indices,
    ``M_aa = B_aa`` is constant and ``M_ra = B_ra``, so

        det M(s) = det B_aa * det(M_rr(s) - B_ra B_aa^-1 M_ar(s)),

    and the Schur complement has the same form ``s D' + B' + C' diag(e^{-s tau}) S'`` with
    ``D' = D_rr``, ``B' = B_rr - B_ra B_aa^-1 B_ar``, ``C' = C_r - B_ra B_aa^-1 C_a``, ``S' = S_r``
    (the delayed variables are all kept).  ``E`` is reduced likewise, so the gains of kept
    outputs are unchanged too.

    Raises
    ------
    NumericalError
        ``B_aa`` is singular or badly conditioned (then the engine is not of this kind).

    Examples
    --------
    >>> from synthetic import synthetic_engine, condensed
    >>> e = synthetic_engine(2, check=False)
    >>> e.n_variables, condensed(e).n_variables
    (30, 15)
    """
    n = engine.n_variables
    D, B, C, E = engine.D, engine.B, engine.C, engine.E
    delayed = set(engine.link_variable_index.tolist())
    a = [i for i in range(n) if not D[i].any() and not D[:, i].any() and i not in delayed]
    r = [i for i in range(n) if i not in set(a)]
    if not a:
        return engine
    Baa = B[np.ix_(a, a)]
    if np.linalg.cond(Baa) > 1e10:
        raise NumericalError(f"engine '{engine.name}': the undelayed algebraic block is singular")
    X = np.linalg.solve(Baa.T, B[np.ix_(r, a)].T).T                 # B_ra B_aa^-1
    return Engine(name=engine.name, variables=[engine.variables[i] for i in r],
                  inputs=engine.inputs, equations=[engine.equations[i] for i in r],
                  D=D[np.ix_(r, r)], B=B[np.ix_(r, r)] - X @ B[np.ix_(a, r)],
                  C=C[r] - X @ C[a], E=E[r] - X @ E[a], links=engine.links,
                  delays=engine.delays,
                  channels={k: c for k, c in engine.channels.items()
                            if c.output in {engine.variables[i] for i in r}},
                  defaults=engine.defaults)


def notch_depth(w) -> float:
    """Depth of the deepest notch of ``|w|`` on a frequency grid, as a ratio (1: no notch).

    ``min_i |w_i| / min(max_{j <= i} |w_j|, max_{j >= i} |w_j|)``: each point against the lower
    of the highest levels on its two sides, so a monotone roll-off towards the band edge is not a
    notch but a dip between two higher levels is.

    Examples
    --------
    >>> from synthetic import notch_depth
    >>> float(notch_depth([1.0, 0.5, 0.25]))          # roll-off
    1.0
    >>> float(notch_depth([1.0, 0.05, 0.8]))          # a notch 0.05 / 0.8 deep
    0.0625
    """
    m = np.abs(np.asarray(w))
    left = np.maximum.accumulate(m)
    right = np.maximum.accumulate(m[::-1])[::-1]
    return float(np.min(m / np.minimum(left, right)))


def is_accepted(engine: Engine, fmax: float) -> bool:
    """The acceptance test of a synthetic engine (see the module docstring).

    (1) every channel on 400 points of ``(0, fmax]``: no notch deeper than 20 dB
    (:func:`notch_depth` >= 0.1) and ``min |W| >= 0.01 max |W|``;
    (2) no root of ``det M(s)`` with ``Re s >= -0.1 fmax``: the argument-principle count
    (:func:`selector.analysis.roots.count_in_box`) on the box ``[-0.1 fmax, R] x [-R, R]`` is zero, ``R``
    a proven bound on ``|s|`` of every such root (:func:`selector.analysis.roots.root_bound`); both on the
    :func:`condensed` engine, which has the same roots and fewer variables.

    Examples
    --------
    >>> from synthetic import synthetic_engine, is_accepted
    >>> is_accepted(synthetic_engine(3, seed=0), 50.0)
    True
    """
    f = np.linspace(fmax / 400, fmax, 400)
    try:
        engine = condensed(engine)
        W = gains(engine, f)
    except NumericalError:
        return False
    for w in W.values():
        if not (np.all(np.isfinite(w)) and notch_depth(w) >= _NOTCH
                and np.abs(w).min() >= _FLOOR * np.abs(w).max()):
            return False
    sigma = -_MARGIN * fmax
    R = root_bound(engine, sigma)
    if R is None or not np.isfinite(R):
        return False
    R = 1.01 * max(R, 1.0)
    return count_in_box(engine, (sigma, R, -R, R)) == 0


_CHAINS: dict[tuple[int, float], list] = {}


def _chain(k: int, seed: int, fmax: float) -> tuple[Draw, ...]:
    """The first ``k`` accepted draws for ``(seed, fmax)``, extending the cached chain.

    Master units are taken in order; unit ``number`` is tried with attempts 0, 1, ... (up to
    12 for a unit that creates devices, 3 for a later delay of a device, whose draw has little
    leverage) and skipped if none is accepted; a unit whose device was skipped is skipped too.
    The skeleton (unit 1) is checked together with unit 2 (the first engine has 2 delays) and
    re-drawn up to 40 times.  The chain depends only on ``(seed, fmax)``: the engines stay nested.
    """
    state = _CHAINS.setdefault((seed, float(fmax)), {"draws": [], "next": 1})
    draws = state["draws"]
    while len(draws) < k:
        number = state["next"]
        if number > 10 * K_MAX:
            raise NumericalError(f"synthetic engine seed={seed}: only {len(draws)} delays "
                                 f"accepted in {number - 1} units")
        unit = units(number)[-1]
        present = {name for d in draws for name in d.unit.creates}
        if unit.creates or unit.device in present:
            budget = _MAX_ATTEMPTS if number == 1 else (12 if unit.creates else 3)
            for attempt in range(budget):
                trial = [Draw(unit, number, attempt)]
                if number == 1:
                    trial.append(Draw(units(2)[1], 2, 0))
                candidate = tuple(draws) + tuple(trial)
                text = _render(len(candidate), seed, _plan(candidate, seed), fmax, 0.05)
                if is_accepted(parse_engine(text), fmax):
                    draws.extend(trial)
                    break
            else:
                if number == 1:
                    raise NumericalError(f"synthetic engine seed={seed}: no accepted skeleton "
                                         f"in {budget} attempts")
        state["next"] = max(number + 1, draws[-1].number + 1 if draws else 1)
    return tuple(draws[:k])


def _check_args(k, seed, fmax=50.0, tolerance=0.05):
    if not (isinstance(k, (int, np.integer)) and K_MIN <= k <= K_MAX):
        raise InputError(f"synthetic engine: k must be an integer in {K_MIN}..{K_MAX}, got {k!r}")
    if not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise InputError(f"synthetic engine: seed must be a non-negative integer, got {seed!r}")
    for name, value in (("fmax", fmax), ("tolerance", tolerance)):
        if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
            raise InputError(f"synthetic engine: {name} must be a positive number, got {value!r}")


def synthetic_yaml(k: int, seed: int = 0, *, fmax: float = 50.0, tolerance: float = 0.05,
                   check: bool = True) -> str:
    """The text of an engine file with ``k`` delays (2..40), deterministic in ``(k, seed)``.

    Parameters
    ----------
    k : int
        Number of delays, 2..40.
    seed : int
        Seed of the random coefficients (``numpy.random.default_rng([seed, unit, attempt])``).
    fmax, tolerance : float
        The file's ``selection:`` defaults; ``fmax`` (Hz) is also the band of the acceptance test.
    check : bool
        Accept (and if needed re-draw) every engine with 2..k delays (see the module docstring);
        ``False``: attempt 0 everywhere, no check.

    Returns
    -------
    str
        YAML text readable by :func:`selector.model.parse_engine` and the CLI.

    Examples
    --------
    >>> from synthetic import synthetic_yaml
    >>> text = synthetic_yaml(4, seed=2)
    >>> text.splitlines()[0]
    '# Synthetic staged-combustion engine: 4 delays, seed 2 (tests/synthetic.py).'
    """
    _check_args(k, seed, fmax, tolerance)
    draws = _chain(k, seed, fmax) if check else tuple(
        Draw(u, i) for i, u in enumerate(units(k), start=1))
    return _render(k, seed, _plan(draws, seed), fmax, tolerance)


def synthetic_engine(k: int, seed: int = 0, *, fmax: float = 50.0, tolerance: float = 0.05,
                     check: bool = True) -> Engine:
    """:func:`synthetic_yaml` parsed by :func:`selector.model.parse_engine`.

    Examples
    --------
    >>> from synthetic import synthetic_engine
    >>> e = synthetic_engine(7, seed=0)
    >>> len(e.delays), sorted(e.channels)
    (7, ['W_D1', 'W_DG1', 'W_DG2'])
    """
    text = synthetic_yaml(k, seed, fmax=fmax, tolerance=tolerance, check=check)
    return parse_engine(text, file=f"<synthetic k={k} seed={seed}>")


def draws(k: int, seed: int = 0, *, fmax: float = 50.0) -> tuple[Draw, ...]:
    """The units and attempts behind ``synthetic_engine(k, seed, fmax=fmax)`` (checked).

    A unit missing from the master sequence :func:`units` was skipped (no accepted draw);
    ``attempt > 0`` marks a re-drawn unit.

    Examples
    --------
    >>> from synthetic import draws
    >>> [d.unit.delay for d in draws(3, seed=0)]
    ['tauP1', 'tauP1r', 'tauD1']
    """
    _check_args(k, seed, fmax)
    return _chain(k, seed, fmax)

