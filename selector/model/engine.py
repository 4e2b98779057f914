"""The linear engine model: named variables, delay links and the matrices of paper eq. (4)-(6).

The model is the delay differential-algebraic system (paper eqs. 4-6)

    D x'(t) + B x(t) + sum_l C[:, l] x_{j(l)}(t - tau_l) = E u(t),

with one *delay link* ``l`` per distinct (variable, delay) pair.  In the Laplace domain the
characteristic matrix is

    M(s) = s D + B + C diag(exp(-s tau)) S,        S[l, j(l)] = 1,

and the exact gains are ``X = M(s)^-1 E U``.  Because the delays enter only through the ``L``
scalars ``exp(-s tau_l)``, every approximation ``exp(-s tau_l) -> F_l(s tau_l)`` is a rank-``L``
change of ``M``; the selector exploits that.

This module holds the immutable data objects; :func:`selector.model.load_engine` reads them
from YAML (:mod:`selector.model.yaml_file`) or matrix files (:mod:`selector.model.matrices`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Mapping, NamedTuple

import numpy as np

from ..arrays import frozen
from ..errors import ModelError
from ..linalg import characteristic_matrix


class Link(NamedTuple):
    """A delay link ``y = x(t - tau)``: one (variable, delay name) pair (paper eqs. 6-7)."""

    variable: str
    delay: str


@dataclass(frozen=True)
class Channel:
    """A complex gain ``W(jw) = output(jw) / input(jw)`` scored by the selector."""

    name: str
    output: str
    input: str


def _seconds(name: str, tau, source: str) -> float:
    """A delay's value, checked as every engine's is (an API's :meth:`Engine.with_delays` too):
    finite and > 0 seconds."""
    try:
        value = float(tau)
    except (TypeError, ValueError):
        value = None
    if value is None or not (math.isfinite(value) and value > 0):
        raise ModelError(f"delay '{name}' = {tau!r} s must be a finite number > 0",
                         file=source or None, field=f"delays.{name}")
    return value


@dataclass(frozen=True, eq=False)
class Engine:
    """A linearized engine model in normalized deviations.

    Attributes
    ----------
    name : str
    variables : tuple of str
        Unknowns, in state order.  Row ``i`` of every matrix is equation ``equations[i]``.
    inputs : tuple of str
        Exogenous signals (undelayed).
    equations : tuple of str
        Equation names, one per variable.
    D, B : ndarray, shape (N, N)
        Coefficients of ``x'`` and of ``x`` (paper's ``d_ij``, ``b_ij``).
    C : ndarray, shape (N, L)
        Column ``l`` multiplies the delayed value ``x_{j(l)}(t - tau_l)`` of link ``l``
        (paper's ``c_ij`` gathered by link).
    E : ndarray, shape (N, K)
        Input matrix, right-hand side: ``M(s) X = E U``.
    links : tuple of Link
        The delay links, in column order of ``C``.
    delays : mapping str -> float
        Named delays in seconds.
    channels : mapping str -> Channel
    gas_paths : mapping str -> tuple of str
        Delays belonging to one gas path (for the 10 % rule ``tau + tau' < 0.1/fmax``).
    defaults : mapping
        The file's ``selection:`` block (``fmax``, ``tolerance`` ...), overridden by CLI flags.
    description, source : str
        Free text, and the file the model was read from.
    """

    name: str
    variables: tuple[str, ...]
    inputs: tuple[str, ...]
    equations: tuple[str, ...]
    D: np.ndarray
    B: np.ndarray
    C: np.ndarray
    E: np.ndarray
    links: tuple[Link, ...]
    delays: Mapping[str, float]
    channels: Mapping[str, Channel] = field(default_factory=dict)
    gas_paths: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    defaults: Mapping[str, object] = field(default_factory=dict)
    description: str = ""
    source: str = ""

    def __post_init__(self):
        set_ = object.__setattr__
        for name in ("D", "B", "C", "E"):
            set_(self, name, frozen(getattr(self, name)))
        set_(self, "variables", tuple(self.variables))
        set_(self, "inputs", tuple(self.inputs))
        set_(self, "equations", tuple(self.equations))
        set_(self, "links", tuple(Link(*l) for l in self.links))
        set_(self, "delays", MappingProxyType({k: _seconds(k, v, self.source)
                                               for k, v in self.delays.items()}))
        set_(self, "channels", MappingProxyType(dict(self.channels)))
        set_(self, "gas_paths", MappingProxyType({k: tuple(v) for k, v in self.gas_paths.items()}))
        set_(self, "defaults", MappingProxyType(dict(self.defaults)))
        n, k, nl = len(self.variables), len(self.inputs), len(self.links)
        shapes = {"D": (n, n), "B": (n, n), "C": (n, nl), "E": (n, k)}
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"Engine.{name} has shape {getattr(self, name).shape}, expected {shape}")

    # --- derived structure -------------------------------------------------------------------
    @property
    def n_variables(self) -> int:
        return len(self.variables)

    @property
    def n_links(self) -> int:
        return len(self.links)

    @property
    def link_variable_index(self) -> np.ndarray:
        """Index ``j(l)`` of the delayed variable of each link."""
        return np.array([self.variables.index(l.variable) for l in self.links], dtype=int)

    @property
    def link_tau(self) -> np.ndarray:
        """Delay ``tau_l`` (s) of each link."""
        return np.array([self.delays[l.delay] for l in self.links], dtype=float)

    @property
    def S(self) -> np.ndarray:
        """Selection matrix, shape (L, N): ``(S x)_l = x_{j(l)}``."""
        s = np.zeros((self.n_links, self.n_variables))
        s[np.arange(self.n_links), self.link_variable_index] = 1.0
        return s

    def links_of(self, delay: str) -> tuple[int, ...]:
        """Column indices of the links that use ``delay``."""
        return tuple(i for i, l in enumerate(self.links) if l.delay == delay)

    @property
    def differential_rows(self) -> np.ndarray:
        """Boolean mask of equations with a derivative term (the others are algebraic)."""
        return np.any(self.D != 0, axis=1)

    def characteristic_matrix(self, s) -> np.ndarray:
        """Exact ``M(s) = sD + B + C diag(e^{-s tau}) S`` for an array of ``s``; shape (..., N, N)
        (:func:`selector.linalg.characteristic_matrix`)."""
        s = np.asarray(s, dtype=complex)
        return characteristic_matrix(s, self.D, self.B, self.C, self.S,
                                     np.exp(-s[..., None] * self.link_tau))

    def with_delays(self, **taus: float) -> "Engine":
        """A copy with some delays changed (seconds).

        Raises
        ------
        KeyError
            A delay the engine does not have.
        ModelError
            A value that is not a finite number > 0 (as in an engine file).

        Examples
        --------
        >>> from selector.model import load_engine
        >>> eng = load_engine("engines/gas_generator.yaml")
        >>> eng.with_delays(tau22=0.012).delays["tau22"]
        0.012
        >>> eng.with_delays(tau22=-1)
        Traceback (most recent call last):
        ...
        selector.errors.ModelError: engines/gas_generator.yaml: field 'delays.tau22': delay 'tau22' = -1 s must be a finite number > 0
        """
        unknown = set(taus) - set(self.delays)
        if unknown:
            raise KeyError(f"unknown delay(s): {', '.join(sorted(unknown))}")
        d = dict(self.delays)
        d.update(taus)
        return replace(self, delays=d)
