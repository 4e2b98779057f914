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
>>> from selector.analysis.frequency import gain
>>> eng = load_engine("engines/gas_generator.yaml")
>>> abs(gain(eng, "W_GO", [1.0, 10.0])).round(4)
array([0.4051, 0.4413])
>>> abs(gain(eng, "W_GO", [1.0, 10.0], {"tau22": "P2,2", "tau22r": "none"})).round(4)
array([0.405 , 0.4236])
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from .. import linalg
from ..approximants import approximant
from ..errors import InputError, NumericalError, SelectorError, show_value
from ..model import Channel, Engine, Link

__all__ = ["resolve_links", "link_factors", "characteristic_matrix", "solve", "response",
           "gain", "gains", "gains_dropped", "static_gains"]


def _approximant(value):
    """An approximant object from a name, an object, or ``None`` (= exact delay)."""
    if value is None:
        return None
    if isinstance(value, str):
        try:
            return approximant(value)
        except SelectorError:
            raise
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(f"unknown approximant '{value}': {exc}") from None
    if callable(value) or hasattr(value, "response"):
        return value
    raise InputError(f"not an approximant: {show_value(value)}")


def resolve_links(engine: Engine, selection: Mapping | None = None) -> tuple:
    """The approximant of every link of ``engine`` (``None`` = exact ``exp(-s tau)``).

    Parameters
    ----------
    engine : Engine
    selection : mapping, optional
        Keys are delay names (all links of that delay) or :class:`~selector.model.Link`
        or its label ``"delay[variable]"`` (one link; wins over its delay); values are approximant names (``"P2,2"``, ``"none"``)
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
        elif isinstance(key, str) and key not in engine.delays and _link_label(engine, key):
            by_link[_link_label(engine, key)] = _approximant(value)
        elif isinstance(key, str):
            if key not in engine.delays:
                known = ", ".join(engine.delays) or "none"
                raise InputError(f"engine '{engine.name}' has no delay '{key}' (delays: {known})")
            by_delay[key] = _approximant(value)
        else:
            raise InputError(f"selection key {key!r} is neither a delay name nor a link")
    return tuple(by_link[l] if l in by_link else by_delay.get(l.delay) for l in engine.links)


def _link_label(engine: Engine, key: str):
    """The :class:`Link` of a per-link label ``delay[variable]``, or None."""
    if not (key.endswith("]") and "[" in key):
        return None
    d, var = key[:-1].split("[", 1)
    link = Link(var, d)
    return link if link in engine.links else None


def link_factors(engine: Engine, s, selection: Mapping | None = None) -> np.ndarray:
    """Link factors ``f_l(s)``: ``exp(-s tau_l)`` or ``F_l(s tau_l)``; shape ``(L, ns)``."""
    s = np.atleast_1d(np.asarray(s, dtype=complex))
    taus = engine.link_tau
    out = np.exp(-np.outer(taus, s))
    for l, approx in enumerate(resolve_links(engine, selection)):
        if approx is None:
            continue
        if callable(approx):
            out[l] = approx(s * taus[l])
        elif np.all(s.real == 0):               # an object known only on the axis: F(jx)
            out[l] = approx.response(s.imag * taus[l])
        else:
            raise InputError(f"approximant {getattr(approx, 'name', approx)!r} is known only "
                             "on the imaginary axis (it has response(x), no F(z))")
    return out


def characteristic_matrix(engine: Engine, s, factors) -> np.ndarray:
    """``M(s) = sD + B + C diag(factors) S`` for each ``s``; shape ``(ns, N, N)``."""
    s = np.atleast_1d(np.asarray(s, dtype=complex))
    factors = np.asarray(factors, dtype=complex).reshape(engine.n_links, s.size)
    return linalg.characteristic_matrix(s, engine.D, engine.B, engine.C, engine.S, factors.T)


def _where(s) -> str:
    s = complex(s)
    if s.real == 0:
        return f"f = {s.imag / (2 * np.pi):.6g} Hz"
    return f"s = {s:.6g}"


def solve(engine: Engine, s, factors, rhs=None, *, check: bool = True, rows=None) -> np.ndarray:
    """``X = M(s)^-1 R`` for a batch of ``s``, ``R = E`` by default; shape ``(ns, N, K)``.

    One call of :func:`selector.linalg.solve_characteristic` (rows and columns equilibrated,
    streamed in blocks of points within the memory budget, sparse LU where ``M`` is sparse; with
    ``check``, the reciprocal condition that flags near-singular points).

    Parameters
    ----------
    engine : Engine
    s : array_like of complex
    factors : array_like, shape (L, ns)
        Link factors (:func:`link_factors`).
    rhs : ndarray, shape (N, K), optional
        Right-hand side; default ``engine.E``.
    check : bool
        Raise when ``M`` is ill-conditioned somewhere (reciprocal condition below
        :data:`selector.linalg.RCOND_MIN`); without it only exactly singular points raise.
    rows : array_like of int, optional
        Return only these rows of ``X``: shape ``(ns, len(rows), K)``.

    Raises
    ------
    NumericalError
        ``M(s)`` is singular or near-singular at some ``s`` (a characteristic root on or next to
        the imaginary axis), or the factors are not finite.
    """
    s = np.atleast_1d(np.asarray(s, dtype=complex))
    factors = np.asarray(factors, dtype=complex).reshape(engine.n_links, s.size)
    bad = ~np.all(np.isfinite(factors), axis=0) | ~np.isfinite(s)
    where = engine.source or f"engine '{engine.name}'"
    if bad.any():
        raise NumericalError(f"{where}: non-finite delay-link factor at "
                             f"{_where(s[np.argmax(bad)])} (approximant pole on the axis?)")
    R = engine.E if rhs is None else np.asarray(rhs)
    X, rcond = linalg.solve_characteristic(s, engine.D, engine.B, engine.C, engine.S, factors.T,
                                           R, condition=check, rows=rows)
    if check:
        bad = ~(rcond >= linalg.RCOND_MIN)
    else:
        bad = ~np.all(np.isfinite(X), axis=(1, 2))
    if bad.any():
        i = int(np.argmin(rcond)) if check else int(np.flatnonzero(bad)[0])
        cond = f"reciprocal condition {rcond[i]:.2g}; " if check else ""
        raise NumericalError(
            f"{where}: M(s) = sD + B + C F(s) S is singular or near-singular at {_where(s[i])} "
            f"({cond}{int(bad.sum())} of {s.size} points): a characteristic root lies on or "
            "next to the imaginary axis")
    return X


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
    X = solve(engine, s, link_factors(engine, s, selection), engine.E[:, [k]])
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


def static_gains(engine: Engine) -> dict[str, tuple[complex, complex]] | None:
    """``{channel: (W(0), W(0) with the delays dropped)}``, or None when ``M(0)`` is singular.

    At ``s = 0`` every delay factor is 1, so both are the gains of ``(B + C S)^-1 E``; they
    differ only through the different assembly (a check of the model, and what ``show`` prints).

    Examples
    --------
    >>> from selector.model import load_engine
    >>> g = static_gains(load_engine("engines/gas_generator.yaml"))
    >>> {ch: round(exact.real, 4) for ch, (exact, dropped) in g.items()}
    {'W_GO': 0.4049, 'W_GF': 0.3304}
    >>> all(abs(exact - dropped) < 1e-12 for exact, dropped in g.values())
    True
    """
    try:
        w0, w0d = gains(engine, 0.0), gains_dropped(engine, 0.0)
    except NumericalError:
        return None
    return {name: (complex(w0[name]), complex(w0d[name])) for name in engine.channels}
