"""Checks of an assembled engine model: coefficients in range, channels that can carry a gain,
regularity, and delays the band can resolve.

The regularity check costs about as much as a sparse LU of ``M(s)`` (a 3,000-variable chain in
a fraction of a second, where a dense SVD took minutes and gigabytes): a structural test on the
sparsity pattern (a maximum bipartite matching of equations to variables,
:func:`scipy.sparse.csgraph.maximum_bipartite_matching`), then a numerical one (sparse LU of the
equilibrated ``M(s)`` at a few pseudo-random complex ``s`` and inverse iteration for its
smallest singular value).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph
from scipy.sparse.linalg import norm as sparse_norm, splu

from ..errors import ModelError, SettingError, listed
from .engine import Engine

__all__ = ["check_coefficients", "check_channels", "check_regular", "check_delay_band",
           "COEFFICIENT_LIMIT", "BAND_LIMIT"]

#: Largest magnitude of a model coefficient.  The model is in normalized deviations, so its
#: coefficients are time constants (s) and gains of order 1e-4..1e4; beyond 1e100 the products
#: formed by the analysis (``s D`` at 1e3 rad/s, squares in the solves) come near the float
#: overflow at 1.8e308.
COEFFICIENT_LIMIT = 1e100

#: Largest band of a delay, ``x_max = 2 pi fmax tau`` (rad), the search can be trusted on.
#: ``e^{-j w tau}`` turns ``fmax tau`` times over the band; the band grid
#: (:func:`selector.selection.evaluate.band_grid`, 500 linear points) samples a turn fewer than
#: three times beyond ``x_max = 2 pi 500 / 3 ~ 1000``, so maxima between grid points are missed;
#: and no candidate of order <= 40 follows the phase that far (a Pade ``Pn,n`` keeps 5 %
#: accuracy to about ``x = n``).
BAND_LIMIT = 1000.0


def _where(engine: Engine, file: str | None) -> str | None:
    return file or engine.source or None


# --- coefficients -----------------------------------------------------------------------------
def check_coefficients(engine: Engine, file: str | None = None) -> None:
    """Raise ModelError for a coefficient that is not finite or beyond
    :data:`COEFFICIENT_LIMIT`, naming the equation and the term.

    Examples
    --------
    >>> import dataclasses
    >>> check_coefficients(engine) is None                 # the bundled gas generator
    True
    >>> B = engine.B.copy(); B[0, 0] = np.nan
    >>> check_coefficients(dataclasses.replace(engine, B=B))
    Traceback (most recent call last):
    ...
    selector.errors.ModelError: engines/gas_generator.yaml: equation 'ox_feed': term 'G220': coefficient nan is out of range ...
    """
    terms = (("D", "der({})", engine.variables), ("B", "{}", engine.variables),
             ("C", "{}(t - {})", engine.links), ("E", "{}", engine.inputs))
    for name, form, columns in terms:
        a = getattr(engine, name)
        bad = ~(np.abs(a) <= COEFFICIENT_LIMIT)               # also catches nan
        if bad.any():
            i, j = np.argwhere(bad)[0]
            col = columns[j]
            term = form.format(*col) if isinstance(col, tuple) else form.format(col)
            value = -a[i, j] if name == "E" else a[i, j]
            raise ModelError(f"coefficient {value:g} is out of range (|c| <= "
                             f"{COEFFICIENT_LIMIT:g}; did constants overflow?)",
                             file=_where(engine, file), equation=engine.equations[i], term=term)


def check_channels(engine: Engine, file: str | None = None) -> None:
    """Raise ModelError for a channel whose input enters no equation (its gain is 0)."""
    for name, ch in engine.channels.items():
        k = engine.inputs.index(ch.input)
        if not np.any(engine.E[:, k]):
            raise ModelError(f"input '{ch.input}' enters no equation, so the gain is identically "
                             "zero", file=_where(engine, file),
                             field=f"channels.{name}", term=ch.input)


# --- regularity --------------------------------------------------------------------------------
def _pattern(engine: Engine) -> sparse.csr_array:
    """Sparsity pattern of ``M(s)``: ``|D| + |B| + |C| S`` as a 0/1 sparse matrix."""
    n = engine.n_variables
    C = sparse.csr_array(np.abs(engine.C))
    S = sparse.csr_array((np.ones(engine.n_links), (np.arange(engine.n_links),
                                                    engine.link_variable_index)),
                         shape=(engine.n_links, n))
    M0 = sparse.csr_array(np.abs(engine.D)) + sparse.csr_array(np.abs(engine.B)) + C @ S
    M0.data[:] = 1.0
    M0.eliminate_zeros()
    return M0


def _hall_violator(M0: sparse.csr_array, match_col: np.ndarray) -> tuple[list[int], list[int]]:
    """From an unmatched equation, the equations reached by alternating paths and the variables
    they involve: more equations than variables (Hall's condition fails there)."""
    row_of_col = np.full(M0.shape[1], -1)
    matched = np.flatnonzero(match_col >= 0)
    row_of_col[match_col[matched]] = matched
    start = int(np.flatnonzero(match_col < 0)[0])
    rows, cols, queue = {start}, set(), [start]
    while queue:
        r = queue.pop()
        for c in M0.indices[M0.indptr[r]:M0.indptr[r + 1]]:
            if c not in cols:
                cols.add(int(c))
                nxt = int(row_of_col[c])
                if nxt >= 0 and nxt not in rows:
                    rows.add(nxt)
                    queue.append(nxt)
    return sorted(rows), sorted(cols)


def _smallest_singular(M: sparse.csc_array, rng) -> tuple[float, np.ndarray | None]:
    """Estimate of ``sigma_min(M)`` (from above) and its left singular vector ``u`` (``u^H M``
    small: the combination of equations that vanishes), by inverse iteration on ``M M^H``
    through one sparse LU.  An exactly singular ``M`` has ``sigma_min = 0``; its ``u`` comes
    from ``M + delta I`` for the first small ``delta`` that factors (None if none does)."""
    n = M.shape[0]
    shift = 0.0
    for delta in (0.0, 1e-12, 1e-8, 1e-4):
        try:
            lu = splu((M + delta * sparse.eye_array(n, format="csc")).tocsc() if delta else M)
            shift = delta
            break
        except RuntimeError:                   # "Factor is exactly singular"
            continue
    else:
        return 0.0, None
    u = rng.standard_normal(n) + 1j * rng.standard_normal(n)
    u /= np.linalg.norm(u)
    growth = 0.0
    with np.errstate(all="ignore"):
        for _ in range(3):
            v = lu.solve(lu.solve(u, trans="H"))           # (M M^H)^-1 u
            growth = np.linalg.norm(v)
            if not (np.isfinite(growth) and growth > 0):
                return 0.0, u
            u = v / growth
    return (0.0 if shift else 1.0 / math.sqrt(growth)), u


def check_regular(engine: Engine, file: str | None = None, rtol: float = 1e-11) -> None:
    """Raise ModelError when ``det(sD + B + C diag(e^{-s tau}) S) == 0`` identically.

    Structural test first: a maximum matching of equations to the variables they contain
    (:func:`scipy.sparse.csgraph.maximum_bipartite_matching`); an equation left unmatched
    belongs to a set of equations that involve fewer variables than their number, named in
    the message.  Then the generic-rank test: ``M(s)`` (rows and columns equilibrated) at a few
    pseudo-random complex ``s`` spread over 0.1-1000 rad/s; a regular system is singular only
    at its isolated characteristic roots, so ``sigma_min / sigma_max < rtol`` at *all* of them
    means the determinant vanishes identically.  ``sigma_min`` is estimated from above by
    inverse iteration with a sparse LU (so the test never calls a regular system singular) and
    ``sigma_max`` from below by the largest column norm; the dependent equations are named
    from the left singular vector.

    Examples
    --------
    >>> import dataclasses
    >>> check_regular(engine) is None                      # the bundled gas generator
    True
    >>> check_regular(dataclasses.replace(engine, B=0 * engine.B, D=0 * engine.D))
    Traceback (most recent call last):
    ...
    selector.errors.ModelError: engines/gas_generator.yaml: term 'p22': variable 'p22' appears in no equation (structurally singular system)
    """
    file = _where(engine, file)
    M0 = _pattern(engine)
    for j in np.flatnonzero(np.diff(M0.tocsc().indptr) == 0):
        raise ModelError(f"variable '{engine.variables[j]}' appears in no equation "
                         "(structurally singular system)", file=file, term=engine.variables[j])
    for i in np.flatnonzero(np.diff(M0.indptr) == 0):
        raise ModelError("equation has no variable term (structurally singular system)",
                         file=file, equation=engine.equations[i])
    match = csgraph.maximum_bipartite_matching(M0, perm_type="column")
    if np.any(match < 0):
        rows, cols = _hall_violator(M0, match)
        raise ModelError(f"structurally singular system: the {len(rows)} equations "
                         f"{listed(engine.equations[i] for i in rows)} involve only the "
                         f"{len(cols)} variable(s) {listed(engine.variables[j] for j in cols)}",
                         file=file)

    rng = np.random.default_rng(20170101)
    mags = np.array([0.1, 3.0, 60.0, 1000.0]) * rng.uniform(0.7, 1.4, 4)
    s_points = mags * np.exp(1j * rng.uniform(0.2, 1.4, 4))
    D, B = sparse.csr_array(engine.D), sparse.csr_array(engine.B)
    C = sparse.csr_array(engine.C)
    S = sparse.csr_array((np.ones(engine.n_links), (np.arange(engine.n_links),
                                                    engine.link_variable_index)),
                         shape=(engine.n_links, engine.n_variables))
    tau = engine.link_tau
    u = None
    for s in s_points:
        with np.errstate(all="ignore"):
            M = (s * D + B + (C @ sparse.diags_array(np.exp(-s * tau))) @ S).tocsr()
        if not np.all(np.isfinite(M.data)):
            raise ModelError(f"M(s) = sD + B + C e^(-s tau) S overflows at |s| = {abs(s):.3g} "
                             "rad/s: the coefficients are too large", file=file)
        # equilibrate rows, then columns, by their largest entry (as the dense test did)
        r = np.zeros(M.shape[0])
        np.maximum.at(r, np.repeat(np.arange(M.shape[0]), np.diff(M.indptr)), np.abs(M.data))
        r[r == 0] = 1.0
        M = sparse.diags_array(1.0 / r) @ M
        c = np.zeros(M.shape[1])
        Mc = M.tocsc()
        np.maximum.at(c, np.repeat(np.arange(M.shape[1]), np.diff(Mc.indptr)), np.abs(Mc.data))
        c[c == 0] = 1.0
        Mc = (Mc @ sparse.diags_array(1.0 / c)).tocsc()
        sigma_max = float(sparse_norm(Mc, axis=0).max())
        sigma_min, u = _smallest_singular(Mc, rng)
        if sigma_min >= rtol * sigma_max:
            return
    w = np.abs(u) if u is not None else np.ones(engine.n_variables)
    rows = [engine.equations[i] for i in np.flatnonzero(w > 0.05 * w.max())]
    raise ModelError("structurally singular system: det(sD + B + C e^{-s tau}) = 0 for all "
                     f"s; dependent equations: {listed(rows)}", file=file)


# --- delays the band can resolve ---------------------------------------------------------------
def check_delay_band(engine: Engine, fmax: float, file: str | None = None, *,
                     fmax_given: bool = False) -> None:
    """Raise ModelError for a delay whose band ``x_max = 2 pi fmax tau`` exceeds
    :data:`BAND_LIMIT`: the search could not be trusted there (a delay of 1e300 s).
    ``fmax_given``: the band was given now (not the engine file's), so it is the band's
    fault: a :class:`~selector.errors.SettingError` of ``fmax`` naming the highest it may be.

    Examples
    --------
    >>> check_delay_band(engine, 50.0) is None
    True
    >>> check_delay_band(engine, 1e303)
    Traceback (most recent call last):
    ...
    selector.errors.ModelError: engines/gas_generator.yaml: field 'delays.tau22': delay 'tau22' = 0.011 s has 2 pi fmax tau = 6.91e+301 rad ...
    """
    for name, tau in engine.delays.items():
        x_max = 2 * math.pi * fmax * tau
        if not x_max <= BAND_LIMIT and fmax_given:
            highest = BAND_LIMIT / (2 * math.pi * max(engine.delays.values()))
            raise SettingError("fmax", f"{fmax:g} Hz is beyond the band the frequency grid and "
                               f"the approximants can follow for delay '{name}' = {tau:.6g} s "
                               f"(2 pi fmax tau = {x_max:.3g} rad, at most {BAND_LIMIT:g}): "
                               f"at most {highest:.4g} Hz for this engine")
        if not x_max <= BAND_LIMIT:
            raise ModelError(f"delay '{name}' = {tau:.6g} s has 2 pi fmax tau = {x_max:.3g} rad "
                             f"at fmax = {fmax:g} Hz, beyond the {BAND_LIMIT:g} rad the frequency "
                             "grid and the approximants can follow; lower fmax or check the "
                             "delay's units", file=_where(engine, file),
                             field=f"delays.{name}")
