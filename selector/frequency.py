"""Exact and approximated complex gains of an engine model (paper eqs. 4-7).

The gains solve, on a grid of frequencies, the characteristic system

    M(s) X(s) = E U(s),     M(s) = s D + B + C diag(f(s)) S,

where the link factor ``f_l(s)`` is the exact delay ``exp(-s tau_l)`` or, for an approximated
link, the rational substitute ``F_l(s tau_l)`` (paper eqs. 10-11).  No state-space realization
is built: this is the *rational substitution* the assembled system of :mod:`selector.system`
must reproduce.

Frequencies are in Hz at the API boundary, ``s = j 2 pi f`` inside.

Examples
--------
>>> from selector.model import load_engine
>>> from selector.frequency import gain
>>> eng = load_engine("engines/gas_generator.yaml")                       # doctest: +SKIP
>>> gain(eng, "W_D", [1.0, 10.0])                                          # doctest: +SKIP
>>> gain(eng, "W_D", [1.0, 10.0], {"tau22": "P2,2", "tau22r": "none"})     # doctest: +SKIP
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from .errors import InputError, NumericalError, SelectorError
from .model import Channel, Engine, Link

__all__ = ["resolve_links", "link_factors", "characteristic_matrix", "solve", "response",
           "gain", "gains", "gains_dropped", "RCOND_MIN"]

#: Smallest acceptable reciprocal 1-norm condition number of the equilibrated ``M(j omega)``.
RCOND_MIN = 1e-12


def _approximant(value):
    """An approximant object from a name, an object, or ``None`` (= exact delay)."""
    if value is None:
        return None
    if isinstance(value, str):
        from .approximants import approximant
        try:
            return approximant(value)
        except SelectorError:
            raise
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(f"unknown approximant '{value}': {exc}") from None
    if callable(value):
        return value
    raise InputError(f"not an approximant: {value!r}")


def resolve_links(engine: Engine, selection: Mapping | None = None) -> tuple:
    """The approximant of every link of ``engine`` (``None`` = exact ``exp(-s tau)``).

    Parameters
    ----------
    engine : Engine
    selection : mapping, optional
        Keys are delay names (all links of that delay) or :class:`~selector.model.Link`
        (one link; wins over its delay); values are approximant names (``"P2,2"``, ``"none"``)
        or approximant objects, or ``None`` for exact.  Delays not in the map stay exact.

    Returns
    -------
    tuple
        One entry per link, in ``engine.links`` order.

    Raises
    ------
    InputError
        A key names no delay or link of the engine, or a value is no approximant.
    """
    if not selection:
        return (None,) * engine.n_links
    by_delay, by_link = {}, {}
    for key, value in selection.items():
        if isinstance(key, tuple):
            if len(key) != 2 or Link(*key) not in engine.links:
                raise InputError(f"engine '{engine.name}' has no delay link {tuple(key)!r}")
            by_link[Link(*key)] = _approximant(value)
        elif isinstance(key, str):
            if key not in engine.delays:
                known = ", ".join(engine.delays) or "none"
                raise InputError(f"engine '{engine.name}' has no delay '{key}' (delays: {known})")
            by_delay[key] = _approximant(value)
        else:
            raise InputError(f"selection key {key!r} is neither a delay name nor a link")
    return tuple(by_link[l] if l in by_link else by_delay.get(l.delay) for l in engine.links)


def link_factors(engine: Engine, s, selection: Mapping | None = None) -> np.ndarray:
    """Link factors ``f_l(s)``: ``exp(-s tau_l)`` or ``F_l(s tau_l)``; shape ``(L, ns)``."""
    s = np.atleast_1d(np.asarray(s, dtype=complex))
    taus = engine.link_tau
    out = np.exp(-np.outer(taus, s))
    for l, approx in enumerate(resolve_links(engine, selection)):
        if approx is not None:
            out[l] = approx(s * taus[l])
    return out


def characteristic_matrix(engine: Engine, s, factors) -> np.ndarray:
    """``M(s) = sD + B + C diag(factors) S`` for each ``s``; shape ``(ns, N, N)``."""
    s = np.atleast_1d(np.asarray(s, dtype=complex))
    factors = np.asarray(factors, dtype=complex).reshape(engine.n_links, s.size)
    delayed = (engine.C[None] * factors.T[:, None, :]) @ engine.S          # (ns, N, N)
    return s[:, None, None] * engine.D + engine.B + delayed


def _where(s) -> str:
    s = complex(s)
    if s.real == 0:
        return f"f = {s.imag / (2 * np.pi):.6g} Hz"
    return f"s = {s:.6g}"


def solve(engine: Engine, s, factors, columns=None, rcond_min: float = RCOND_MIN) -> np.ndarray:
    """``X = M(s)^-1 E`` for a batch of ``s``; shape ``(ns, N, K)`` (or ``K = len(columns)``).

    Rows and columns of ``M`` are equilibrated (max-abs scaling), then one batched LU gives
    both ``X`` and ``M^-1``, whose 1-norm condition estimate flags near-singular frequencies.

    Raises
    ------
    NumericalError
        ``M(s)`` is singular or its reciprocal condition is below ``rcond_min`` at some ``s``
        (a characteristic root on or next to the imaginary axis), or the factors are not finite.
    """
    s = np.atleast_1d(np.asarray(s, dtype=complex))
    factors = np.asarray(factors, dtype=complex).reshape(engine.n_links, s.size)
    bad = ~np.all(np.isfinite(factors), axis=0) | ~np.isfinite(s)
    if bad.any():
        raise NumericalError(f"engine '{engine.name}': non-finite delay-link factor at "
                             f"{_where(s[np.argmax(bad)])} (approximant pole on the axis?)")
    E = engine.E if columns is None else engine.E[:, columns]
    M = characteristic_matrix(engine, s, factors)
    n = engine.n_variables
    # equilibrate: engine rows are in different units, which would inflate cond(M) artificially
    r = np.abs(M).max(axis=2, keepdims=True)
    r[r == 0] = 1.0
    Ms = M / r
    c = np.abs(Ms).max(axis=1, keepdims=True)
    c[c == 0] = 1.0
    Ms = Ms / c
    rhs = np.concatenate([E[None] / r, np.broadcast_to(np.eye(n), (s.size, n, n))], axis=2)
    try:
        sol = np.linalg.solve(Ms, rhs)
        ok = True
    except np.linalg.LinAlgError:
        ok = False
    if ok:
        inv = sol[:, :, E.shape[1]:]
        rcond = 1.0 / (np.abs(Ms).sum(axis=1).max(axis=1) * np.abs(inv).sum(axis=1).max(axis=1))
        rcond[~np.isfinite(rcond)] = 0.0
    else:                                        # exactly singular somewhere: locate it
        sv = np.linalg.svd(Ms, compute_uv=False)
        rcond = sv[:, -1] / sv[:, 0]
    if np.any(rcond < rcond_min) or not ok:
        i = int(np.argmin(rcond))
        count = int(np.sum(rcond < rcond_min)) if ok else int(np.sum(rcond < 1e-15))
        raise NumericalError(
            f"engine '{engine.name}': M(s) = sD + B + C F(s) S is singular or near-singular at "
            f"{_where(s[i])} (reciprocal condition {rcond[i]:.2g}; {max(count, 1)} of {s.size} "
            "points): a characteristic root lies on or next to the imaginary axis")
    return sol[:, :, :E.shape[1]] / c.transpose(0, 2, 1)


def _omega(f_hz):
    f = np.asarray(f_hz, dtype=float)
    if not np.all(np.isfinite(f)):
        raise InputError("frequencies must be finite")
    return f, 2j * np.pi * f.ravel()


def response(engine: Engine, f_hz, selection: Mapping | None = None) -> np.ndarray:
    """All gains ``X/U``: shape ``f_hz.shape + (N, K)``; rows follow ``engine.variables``."""
    f, s = _omega(f_hz)
    X = solve(engine, s, link_factors(engine, s, selection))
    return X.reshape(f.shape + X.shape[1:])


def _channel(engine: Engine, channel) -> Channel:
    if isinstance(channel, Channel):
        return channel
    try:
        return engine.channels[channel]
    except (KeyError, TypeError):
        known = ", ".join(engine.channels) or "none"
        raise InputError(f"engine '{engine.name}' has no channel '{channel}' (channels: {known})") \
            from None


def gain(engine: Engine, channel: str | Channel, f_hz, selection: Mapping | None = None
         ) -> np.ndarray:
    """Complex gain ``W(j omega) = [M(j omega)^-1 E]_{o,k}`` of one channel.

    Parameters
    ----------
    engine : Engine
    channel : str or Channel
        Channel name (``engine.channels``) or a Channel object.
    f_hz : array_like
        Frequencies in Hz.
    selection : mapping, optional
        Delay name or Link -> approximant (see :func:`resolve_links`); missing delays are exact.

    Returns
    -------
    ndarray of complex, shape of ``f_hz``
    """
    ch = _channel(engine, channel)
    f, s = _omega(f_hz)
    o, k = engine.variables.index(ch.output), engine.inputs.index(ch.input)
    X = solve(engine, s, link_factors(engine, s, selection), columns=[k])
    return X[:, o, 0].reshape(f.shape)


def gains(engine: Engine, f_hz, selection: Mapping | None = None) -> dict[str, np.ndarray]:
    """Gains of every channel, ``{channel name: complex array shaped like f_hz}``."""
    if not engine.channels:
        return {}
    X = response(engine, f_hz, selection)
    return {name: X[..., engine.variables.index(ch.output), engine.inputs.index(ch.input)]
            for name, ch in engine.channels.items()}


def gains_dropped(engine: Engine, f_hz) -> dict[str, np.ndarray]:
    """Gains with every delay dropped (``F = 1``, the same as mapping each delay to ``"none"``)."""
    f, s = _omega(f_hz)
    X = solve(engine, s, np.ones((engine.n_links, s.size), dtype=complex))
    X = X.reshape(f.shape + X.shape[1:])
    return {name: X[..., engine.variables.index(ch.output), engine.inputs.index(ch.input)]
            for name, ch in engine.channels.items()}
