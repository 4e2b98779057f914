"""Delay models in the LFT form of MATLAB and ControlSystems.jl, read as an engine and written
from one.

MATLAB's ``ss`` with internal delays (``getDelayModel`` / ``setDelayModel``) and
ControlSystems.jl's ``DelayLtiSystem`` (``sys.P``, ``sys.Tau``) describe the same system::

    E x' = A x + B1 u + B2 w
       y = C1 x + D11 u + D12 w
       z = C2 x + D21 u + D22 w
     w_i = z_i(t - tau_i)                    (i = 1 .. m, the internal delays)

A ``.npz`` or ``.mat`` file with these arrays (``docs/export.md`` names each field and gives
the MATLAB and Julia lines that save it) is an engine file: :func:`lft_matrices` turns it into
the arrays of :mod:`selector.model.matrices` (variables ``x``, the delayed signals ``z`` and
the outputs ``y``; one link ``z_i(t - tau_i)`` per internal delay; a channel per output and
input), which are then read and checked as any matrix model.  The exact gains are those of
the LFT: ``y = [P11 + P12 Δ (I - P22 Δ)^-1 P21] u`` with ``Δ = diag(e^{-s tau})``.

:func:`engine_lft` is the way back: the LFT of an engine's exact delay model (``E = D``,
``A = -B``, ``B1 = E_in``, ``B2 = -C``, ``C2`` picking the delayed variables), which
``--export-form lft`` writes beside the approximated system.
"""

from __future__ import annotations

import json
import math
from typing import Mapping

import numpy as np

from ..errors import ModelError
from .engine import Engine

__all__ = ["LFT_MATRICES", "is_lft", "lft_matrices", "engine_lft"]

#: The arrays of the LFT form (the names of MATLAB's ``getDelayModel`` outputs).
LFT_MATRICES = ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22", "E")


def is_lft(raw: Mapping) -> bool:
    """True for the arrays of an LFT delay model (``B2`` and ``C2``, or our export's
    ``lft_A``), False for the ``D B C E`` matrix model."""
    return ("B2" in raw and "C2" in raw) or "lft_A" in raw


def _strings(raw, key, n, default, file, decode_strings):
    if key not in raw:
        return [default(i) for i in range(n)]
    try:
        names = decode_strings(raw[key])
    except TypeError as exc:
        raise ModelError(f"'{key}' must hold strings ({exc})", file=file, field=key) from None
    if len(names) != n:
        raise ModelError(f"{len(names)} names for {n} entries", file=file, field=key)
    return names


def lft_matrices(raw: Mapping, file: str, decode_strings) -> dict:
    """The matrix-model arrays (:mod:`selector.model.matrices`) of the LFT arrays ``raw``.

    Fields (module docstring): ``A`` (n x n) and ``tau`` (m) are required; ``B1`` (n x k),
    ``B2`` (n x m), ``C1`` (p x n), ``C2`` (m x n), ``D11``, ``D12``, ``D21``, ``D22`` are zero
    when missing or empty; ``E`` is the identity when missing or empty (MATLAB's
    ``getDelayModel`` gives ``[]`` for an explicit model).  Optional names: ``state_names``,
    ``input_names``, ``output_names``, ``delay_names`` (one per internal delay; a repeated name
    is one delay with several links, chosen together), ``channel_names`` /
    ``channel_outputs`` (output names) / ``channel_inputs`` (default every output and input
    pair, named ``OUTPUT/INPUT``), ``name``, ``description``, ``selection``.
    ``decode_strings``: the reader of name arrays (:func:`selector.model.matrices.decode_strings`).

    Raises
    ------
    ModelError
        Naming the file and the field (a shape, a non-finite entry, a delay <= 0, a clash of
        names).
    """
    get = (lambda k: raw.get("lft_" + k, raw.get(k))) if "lft_A" in raw else raw.get

    def real(key, value):
        a = np.asarray(value)
        if a.dtype.kind not in "iuf" and not (a.size == 0 and a.dtype.kind in "iufbUSO"):
            raise ModelError(f"'{key}' is not a real matrix (dtype {a.dtype})", file=file,
                             field=key)
        a = a.astype(float)
        if not np.all(np.isfinite(a)):
            raise ModelError(f"'{key}' has non-finite entries", file=file, field=key)
        return a

    if get("A") is None:
        raise ModelError("missing array 'A' of the LFT delay model", file=file, field="A")
    A = real("A", get("A"))
    A = A.reshape(0, 0) if A.size == 0 else np.atleast_2d(A)
    n = A.shape[0]
    if A.shape != (n, n):
        raise ModelError(f"'A' has shape {A.shape}, expected a square matrix", file=file,
                         field="A")
    if "tau" not in raw:
        raise ModelError("missing array 'tau' (the internal delays, s)", file=file, field="tau")
    tau = real("tau", raw["tau"]).ravel()
    m = tau.size
    if m == 0:
        raise ModelError("no internal delay: nothing to approximate", file=file, field="tau")
    for i, t in enumerate(tau):
        if not (math.isfinite(t) and t > 0):
            raise ModelError(f"internal delay {i + 1} = {t:g} s must be > 0", file=file,
                             field="tau")

    def shape_of(key, vector_is_column: bool):
        """The shape of ``key`` as a matrix (None: missing or empty); a 1-D array is a column
        (``B1``, ``D21``) or a row (``C1``, ``D11``, ``D12``)."""
        v = get(key)
        if v is None or np.asarray(v).size == 0:
            return None
        a = real(key, v)
        if a.ndim == 1:
            return (a.size, 1) if vector_is_column else (1, a.size)
        return a.shape

    k = next((sh[1] for sh in (shape_of("B1", True), shape_of("D11", False),
                               shape_of("D21", True)) if sh is not None), 0)
    p = next((sh[0] for sh in (shape_of("C1", False), shape_of("D11", False),
                               shape_of("D12", False)) if sh is not None), 0)

    def mat(key, shape, default=None):
        v = get(key)
        if v is None or np.asarray(v).size == 0:
            return np.zeros(shape) if default is None else default
        a = real(key, v)
        a = a.reshape(shape) if a.ndim < 2 and a.size == shape[0] * shape[1] else a
        if a.shape != shape:
            raise ModelError(f"'{key}' has shape {a.shape}, expected {shape}", file=file,
                             field=key)
        return a

    E = mat("E", (n, n), np.eye(n))
    B1, B2 = mat("B1", (n, k)), mat("B2", (n, m))
    C1, C2 = mat("C1", (p, n)), mat("C2", (m, n))
    D11, D12 = mat("D11", (p, k)), mat("D12", (p, m))
    D21, D22 = mat("D21", (m, k)), mat("D22", (m, m))
    if p == 0:
        raise ModelError("no output (C1 has no rows): no gain to score", file=file, field="C1")
    if k == 0:
        raise ModelError("no input (B1 and D11 have no columns): no gain to score", file=file,
                         field="B1")
    states = _strings(raw, "lft_state_names" if "lft_A" in raw else "state_names", n,
                      lambda i: f"x{i + 1}", file,
                      decode_strings)
    inputs = _strings(raw, "input_names", k, lambda i: f"u{i + 1}", file, decode_strings)
    outputs = _strings(raw, "output_names", p, lambda i: f"y{i + 1}", file, decode_strings)
    delays = _strings(raw, "delay_names", m, lambda i: f"tau{i + 1}", file, decode_strings)
    taken = set(states) | set(inputs)
    signals = []
    for i in range(m):                       # the delayed signals z_i: new names
        name, q = f"z{i + 1}", ""
        while name + q in taken:
            q += "_"
        signals.append(name + q)
        taken.add(name + q)
    out_vars = []
    for y in outputs:                        # an output named like a state keeps its name + _out
        name = y if y not in taken else f"{y}_out"
        while name in taken:
            name += "_"
        out_vars.append(name)
        taken.add(name)
    values: dict[str, float] = {}
    for d, t in zip(delays, tau):
        if d in values and values[d] != t:
            raise ModelError(f"delay '{d}' is given two values ({values[d]:g} s and {t:g} s)",
                             file=file, field="delay_names", term=d)
        values[d] = float(t)
    N = n + m + p
    D, B = np.zeros((N, N)), np.zeros((N, N))
    C, Ein = np.zeros((N, m)), np.zeros((N, k))
    sx, sz, sy = slice(0, n), slice(n, n + m), slice(n + m, N)
    D[sx, sx], B[sx, sx], C[sx], Ein[sx] = E, -A, -B2, B1     # E x' - A x - B2 w = B1 u
    B[sz, sz], B[sz, sx], C[sz], Ein[sz] = np.eye(m), -C2, -D22, D21   # z - C2 x - D22 w = D21 u
    B[sy, sy], B[sy, sx], C[sy], Ein[sy] = np.eye(p), -C1, -D12, D11   # y - C1 x - D12 w = D11 u
    by_output = dict(zip(outputs, out_vars))
    if "channel_names" in raw:
        cn = decode_strings(raw["channel_names"])
        co = decode_strings(raw.get("channel_outputs", np.zeros(0, str)))
        ci = decode_strings(raw.get("channel_inputs", np.zeros(0, str)))
        if not len(cn) == len(co) == len(ci):
            raise ModelError("channel_names/outputs/inputs differ in length", file=file,
                             field="channels")
        for c, o in zip(cn, co):
            if o not in by_output:
                raise ModelError(f"channel output '{o}' is not one of output_names", file=file,
                                 field=f"channels.{c}", term=o)
        co = [by_output[o] for o in co]
    else:
        pairs = [(y, u) for y in outputs for u in inputs]
        cn = [f"{y}/{u}" for y, u in pairs]
        co, ci = [by_output[y] for y, _ in pairs], [u for _, u in pairs]
    out = {"D": D, "B": B, "C": C, "E": Ein,
           "variables": np.array(states + signals + out_vars, dtype=str),
           "inputs": np.array(inputs, dtype=str),
           "equations": np.array([f"state {x}" for x in states]
                                 + [f"delayed signal {z}" for z in signals]
                                 + [f"output {y}" for y in outputs], dtype=str),
           "link_variables": np.array(signals, dtype=str),
           "link_delays": np.array(delays, dtype=str),
           "delay_names": np.array(list(values), dtype=str),
           "taus": np.array(list(values.values()), float),
           "channel_names": np.array(cn, dtype=str), "channel_outputs": np.array(co, dtype=str),
           "channel_inputs": np.array(ci, dtype=str)}
    ours = "lft_A" in raw                    # our --export-form lft file: "selection" there is
    for key, src in (("name", "engine" if ours else "name"),      # the approximants' map
                     ("selection", "lft_selection" if ours else "selection"),
                     ("description", "description"), ("gas_path_names", "gas_path_names"),
                     ("gas_path_delays", "gas_path_delays")):
        if src in raw:
            out[key] = raw[src]
    return out


def engine_lft(engine: Engine, outputs) -> dict:
    """The LFT arrays of ``engine``'s exact delay model (module docstring), with ``outputs``
    (output variables, :func:`selector.analysis.system.output_variables`) as ``y``.

    Every variable is a descriptor state (``E = D`` may be singular: the algebraic
    equations), every delay link an internal delay; ``delay_names`` repeats a delay's name
    for each of its links.
    """
    n, links = engine.n_variables, engine.links
    S = np.zeros((len(links), n))
    for l, link in enumerate(links):
        S[l, engine.variables.index(link.variable)] = 1.0
    C1 = np.zeros((len(outputs), n))
    for i, o in enumerate(outputs):
        C1[i, engine.variables.index(o)] = 1.0
    k, m, p = len(engine.inputs), len(links), len(outputs)
    chans = [c for c in engine.channels.values() if c.output in outputs]
    return {"lft_selection": json.dumps(dict(engine.defaults)),
            "lft_A": -engine.B, "lft_E": engine.D, "B1": engine.E, "B2": -engine.C,
            "C1": C1, "C2": S, "D11": np.zeros((p, k)), "D12": np.zeros((p, m)),
            "D21": np.zeros((m, k)), "D22": np.zeros((m, m)),
            "tau": np.array([engine.delays[l.delay] for l in links], float),
            "delay_names": [l.delay for l in links],
            "lft_state_names": list(engine.variables),
            "channel_names": [c.name for c in chans],
            "channel_outputs": [c.output for c in chans],
            "channel_inputs": [c.input for c in chans]}
