"""A minimality oracle written for the tests, independent of the selector's search.

"Proven minimal" is the selector's strongest claim: no combination of the offered approximants
with fewer added states meets the tolerance.  The selector proves it with its own machinery
(rank-``L`` Woodbury updates of one reference solve, screening on a delays-dropped reference,
tree bounds).  This module re-derives the claim from the definitions alone, sharing none of
that code:

* the model: ``M(jw) = jw D + B + C diag(F) S`` assembled from the :class:`Engine`'s public
  matrices and links, and the gains ``W = [M^-1 E]_{o,k}`` by a full ``numpy.linalg.solve`` per
  combination and frequency (``F_l = e^{-jw tau_l}`` for the exact model);
* the approximants: every closed-form family of ``shared/DOMAIN.md`` section 2 from its own
  formula (Taylor sums, the factorial Pade formula, Paynter's products, chains as powers), as
  ascending polynomial coefficients in ``z = s tau``, deduplicated by value;
* the metric (``shared/DOMAIN.md`` section 3, the project's spec): the modulus error
  ``| |W_a| - |W_e| | / d`` or the complex one ``|W_a - W_e| / d``, ``d = max(|W_e|, floor *
  max_f |W_e|)`` per channel, the maximum over the band's grid and the channels;
* the grid: the scoring grid's definition -- 500 linear points ``fmax/500 .. fmax`` and 250
  geometric ones over three decades up to ``fmax``, near-duplicates merged -- rebuilt here, so
  that a failure found at one of its points is a failure on the selector's grid too;
* the enumeration: every row (one candidate per delay) whose cost ``sum(order x links)`` is
  below a bound, built slot by slot.

:meth:`Oracle.refute` then shows each row fails at some grid frequency: rows are tried at a
few *witness* frequencies first (grid points where earlier rows failed, the most successful
first), and only the survivors are solved on the full grid; a survivor's worst grid point joins
the witnesses.  A row that passes the full grid is a counterexample to the claim.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as npoly

__all__ = ["Factor", "closed_form_factors", "scoring_grid", "Oracle", "Refutation",
           "rows_below", "count_below", "sample_level", "pade_coefficients",
           "paynter_polynomial"]

#: (row, frequency) pairs scored per call in the survivors' stages; rows per block of the
#: witness stage: 8 times as many (:meth:`Oracle.gains` solves them a few MB at a time)
_MATRICES = 4096


# --- the grid ----------------------------------------------------------------------------------
def scoring_grid(fmax: float, n_linear: int = 500, n_log: int = 250,
                 decades: float = 3.0) -> np.ndarray:
    """The band's scoring grid (Hz), rebuilt from its definition (module docstring)."""
    # numpy's linspace / geomspace, so that the points are the selector's to the last bit
    pts = sorted(np.linspace(fmax / n_linear, fmax, n_linear).tolist()
                 + np.geomspace(fmax * 10.0 ** -decades, fmax, n_log).tolist())
    out = [pts[0]]
    for p in pts[1:]:
        if p - out[-1] > 1e-9 * fmax:           # the two grids meet at fmax (and nearly elsewhere)
            out.append(p)
    return np.array(out)


# --- the approximants --------------------------------------------------------------------------
@dataclass(frozen=True)
class Factor:
    """A rational ``F(z) = num(z) / den(z)`` replacing ``e^{-z}``, ``z = s tau``.

    Attributes
    ----------
    name : str
        The first name it was built under; ``aliases`` are the others (same function).
    order : int
        Denominator degree: the states one delay link gains.
    num, den : tuple of float
        Ascending coefficients in ``z``, ``den[0] = 1``.
    """

    name: str
    order: int
    num: tuple
    den: tuple
    aliases: tuple = ()

    def at(self, x) -> np.ndarray:
        """``F(j x)`` for real ``x = w tau``."""
        z = 1j * np.asarray(x, float)
        return npoly.polyval(z, self.num) / npoly.polyval(z, self.den)

    @property
    def names(self) -> tuple:
        return (self.name,) + self.aliases


def _taylor_exp(n: int, scale: float) -> np.ndarray:
    """``sum_{k<=n} (scale z)^k / k!`` (ascending)."""
    return np.array([scale ** k / math.factorial(k) for k in range(n + 1)])


def pade_coefficients(m: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Pade ``Pm,n`` of ``e^{-z}`` by the factorial formula (``shared/DOMAIN.md`` eq. 15)."""
    f = math.factorial
    num = [(-1) ** k * f(m) * f(m + n - k) / (f(m + n) * f(k) * f(m - k)) for k in range(m + 1)]
    den = [f(n) * f(m + n - k) / (f(m + n) * f(k) * f(n - k)) for k in range(n + 1)]
    return np.array(num), np.array(den)


def paynter_polynomial(n: int) -> np.ndarray:
    """Paynter's truncation of ``e^z = ch z + sh z`` (eq. 12) to degree ``n``: ``kc`` factors of
    ``ch`` and ``ks`` of ``sh``, ``n = 2 kc`` (``ks = kc - 1``) or ``n = 2 ks + 1`` (``kc = ks``)."""
    kc, ks = (n // 2, n // 2 - 1) if n % 2 == 0 else ((n - 1) // 2, (n - 1) // 2)
    ch = np.array([1.0])
    for i in range(1, kc + 1):
        ch = npoly.polymul(ch, [1.0, 0.0, 4.0 / ((2 * i - 1) ** 2 * math.pi ** 2)])
    sh = np.array([0.0, 1.0])
    for i in range(1, ks + 1):
        sh = npoly.polymul(sh, [1.0, 0.0, 1.0 / (i ** 2 * math.pi ** 2)])
    return npoly.polyadd(ch, sh)


def _scaled(c: np.ndarray, a: float) -> np.ndarray:
    """Coefficients of ``p(a z)`` from those of ``p(z)``."""
    return np.asarray(c, float) * a ** np.arange(len(c))


def _all_names(max_order: int):
    """``(name, order, num, den)`` of every closed-form family member up to ``max_order``."""
    yield "none", 0, np.array([1.0]), np.array([1.0])
    for n in range(1, max_order + 1):
        yield f"T0,{n}", n, np.array([1.0]), _taylor_exp(n, 1.0)
        for m in range(n + 1):
            yield (f"P{m},{n}", n) + pade_coefficients(m, n)
        yield f"T{n},{n}", n, _taylor_exp(n, -0.5), _taylor_exp(n, 0.5)
        p = paynter_polynomial(n)
        yield f"Pi0,{n}", n, np.array([1.0]), p
        yield f"Pi{n},{n}", n, _scaled(p, -0.5), _scaled(p, 0.5)
        yield f"R{n}(T0,1)", n, np.array([1.0]), npoly.polypow([1.0, 1.0 / n], n)
        if 2 * n <= max_order:
            yield (f"R{n}(T0,2)", 2 * n, np.array([1.0]),
                   npoly.polypow([1.0, 1.0 / n, 0.5 / n ** 2], n))
        yield (f"R{n}(P1,1)", n, npoly.polypow([1.0, -0.5 / n], n),
               npoly.polypow([1.0, 0.5 / n], n))


def closed_form_factors(max_order: int = 6) -> tuple[Factor, ...]:
    """Every distinct closed-form approximant up to ``max_order`` (aliases merged by value)."""
    out: list[Factor] = []
    for name, order, num, den in _all_names(max_order):
        num, den = np.asarray(num, float) / den[0], np.asarray(den, float) / den[0]
        assert len(den) == order + 1 and den[-1] != 0, name
        same = next((i for i, f in enumerate(out) if len(f.num) == len(num)
                     and len(f.den) == len(den) and np.allclose(f.num, num, rtol=1e-12, atol=0)
                     and np.allclose(f.den, den, rtol=1e-12, atol=0)), None)
        if same is None:
            out.append(Factor(name, order, tuple(num), tuple(den)))
        else:
            f = out[same]
            out[same] = Factor(f.name, f.order, f.num, f.den, f.aliases + (name,))
    return tuple(out)


# --- rows --------------------------------------------------------------------------------------
def rows_below(costs, bound: int) -> np.ndarray:
    """Every row (a candidate index per slot) whose total cost is below ``bound``, shape
    (n, slots), built slot by slot (partial rows already at the bound are dropped)."""
    rows = np.zeros((1, 0), np.int16)
    spent = np.zeros(1, int)
    for c in costs:
        c = np.asarray(c, int)
        i, j = np.nonzero(spent[:, None] + c[None, :] < bound)
        rows = np.column_stack([rows[i], j.astype(np.int16)])
        spent = spent[i] + c[j]
    return rows


def count_below(costs, bound: int) -> int:
    """How many rows cost less than ``bound``: the coefficients of the product of the slots'
    cost-count polynomials (a second way to count, for the enumeration's test)."""
    poly = np.array([1], dtype=object)
    for c in costs:
        poly = np.convolve(poly, np.bincount(np.asarray(c, int)).astype(object))
    return int(sum(poly[:bound]))


def sample_level(costs, level: int, n: int, rng) -> np.ndarray:
    """``n`` rows drawn uniformly (with replacement) among those costing exactly ``level``:
    slot by slot, a candidate with the probability of the completions it leaves."""
    costs = [np.asarray(c, int) for c in costs]
    # ways[i][r]: completions of slots i.. costing exactly r
    ways = [None] * len(costs) + [np.array([1] + [0] * level, dtype=object)]
    for i in range(len(costs) - 1, -1, -1):
        w = np.zeros(level + 1, dtype=object)
        for c in costs[i]:
            if c <= level:
                w[c:] += ways[i + 1][:level + 1 - c]
        ways[i] = w
    if ways[0][level] == 0:
        raise ValueError(f"no row costs {level}")
    rows = np.zeros((n, len(costs)), np.int16)
    for k in range(n):
        r = level
        for i, c in enumerate(costs):
            ok = c <= r
            p = np.array([float(ways[i + 1][r - cc]) if o else 0.0 for cc, o in zip(c, ok)])
            j = rng.choice(len(c), p=p / p.sum())
            rows[k, i], r = j, r - c[j]
    return rows


# --- the oracle --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Refutation:
    """What :meth:`Oracle.refute` found.

    Attributes
    ----------
    witness : ndarray of int
        Per row, a grid index where the row's error exceeds the tolerance; -1 where none does
        (the row passes: a counterexample).
    error_at_witness : ndarray of float
        The row's largest channel error at its witness (nan for passing rows).
    full_grid_rows : int
        Rows neither the witnesses nor the coarse grid refuted, solved on the whole grid.
    solves : int
        ``N x N`` systems solved.
    witnesses : tuple of int
        The witness grid indices at the end, the most successful first.
    """

    witness: np.ndarray
    error_at_witness: np.ndarray
    full_grid_rows: int
    solves: int
    witnesses: tuple

    @property
    def passing(self) -> np.ndarray:
        return np.flatnonzero(self.witness < 0)


class Oracle:
    """Gains and errors of approximated models by full solves (module docstring).

    Parameters
    ----------
    engine : selector.model.Engine
        Only its public fields are read: ``D, B, C, E``, ``variables``, ``inputs``, ``links``,
        ``delays``, ``channels``.
    fmax, tolerance : float
    metric : {"modulus", "complex"}
    floor : float
    max_order : int
        Highest candidate order; every slot is offered :func:`closed_form_factors`.
    f_hz : array_like, optional
        The grid (default :func:`scoring_grid`).
    factors : sequence of sequences of Factor, optional
        The candidates of each slot instead (``slots`` order).

    Attributes
    ----------
    slots : list of (str, list of int)
        One per delay with links (the engine's delay order): its name and its links.
    factors : list of tuple of Factor
        Per slot, its candidates; a row holds an index into each.
    costs : list of ndarray of int
        Per slot, each candidate's added states (``order x links``).
    """

    def __init__(self, engine, fmax: float, tolerance: float, *, metric: str = "modulus",
                 floor: float = 0.0, max_order: int = 6, f_hz=None, factors=None):
        self.tolerance, self.metric, self.floor = float(tolerance), metric, float(floor)
        self.f_hz = scoring_grid(fmax) if f_hz is None else np.asarray(f_hz, float)
        self.D, self.B, self.C, self.E = (np.asarray(getattr(engine, k), float)
                                          for k in ("D", "B", "C", "E"))
        n = len(engine.variables)
        var = {v: i for i, v in enumerate(engine.variables)}
        self.S = np.zeros((len(engine.links), n))
        for l, link in enumerate(engine.links):
            self.S[l, var[link.variable]] = 1.0
        self.link_column = self.S.argmax(axis=1)
        self.tau_link = np.array([engine.delays[link.delay] for link in engine.links])
        # slots: one per delay that has links, in the engine's delay order
        self.slots = [(name, [l for l, link in enumerate(engine.links) if link.delay == name])
                      for name in engine.delays]
        self.slots = [(name, links) for name, links in self.slots if links]
        self.slot_tau = np.array([engine.delays[name] for name, _ in self.slots])
        self.slot_of_link = np.empty(len(engine.links), int)
        for i, (_, links) in enumerate(self.slots):
            self.slot_of_link[links] = i
        self.channels = tuple(engine.channels)
        self.out = np.array([var[engine.channels[c].output] for c in self.channels])
        self.inp = np.array([engine.inputs.index(engine.channels[c].input)
                             for c in self.channels])
        self._offer([closed_form_factors(max_order)] * len(self.slots) if factors is None
                    else factors)
        w = 2 * np.pi * self.f_hz
        exact = np.exp(-1j * w[:, None] * self.tau_link[None, :])
        self.We = self.gains(exact[None], np.arange(len(self.f_hz)))[0]     # (nf, nch)
        mag = np.abs(self.We)
        self.d = np.maximum(mag, self.floor * mag.max(axis=0)[None, :])

    def _offer(self, per_slot):
        """The candidates of every slot and their factor tables ``F_c(j w tau_slot)``."""
        self.factors = [tuple(f) for f in per_slot]
        if len(self.factors) != len(self.slots):
            raise ValueError("one list of factors per slot")
        w = 2 * np.pi * self.f_hz
        cmax = max(len(f) for f in self.factors)
        self._tab = np.ones((len(self.slots), cmax, len(w)), complex)
        for i, facs in enumerate(self.factors):
            for c, fac in enumerate(facs):
                self._tab[i, c] = fac.at(w * self.slot_tau[i])
        self.costs = [np.array([f.order * len(links) for f in facs])
                      for (_, links), facs in zip(self.slots, self.factors)]

    def index(self, names: dict) -> np.ndarray:
        """The row of ``{delay: approximant name}`` (any alias)."""
        return np.array([next(c for c, f in enumerate(facs) if names[slot] in f.names)
                         for (slot, _), facs in zip(self.slots, self.factors)])

    # -- the model --
    def gains(self, F: np.ndarray, fidx) -> np.ndarray:
        """Channel gains for link factors ``F`` (n, nf', L) at grid indices ``fidx``, by full
        solves of ``(jw D + B + C diag(F) S) X = E``; shape (n, nf', nch)."""
        s = 2j * np.pi * self.f_hz[np.asarray(fidx)]
        base = s[:, None, None] * self.D[None] + self.B[None]                # (nf', N, N)
        n, nf, _ = F.shape
        N = base.shape[1]
        pairs = np.stack(np.meshgrid(np.arange(n), np.arange(nf), indexing="ij"), -1)
        pairs = pairs.reshape(-1, 2)
        out = np.empty((n, nf, len(self.out)), complex)
        E = self.E.astype(complex)
        block = max(1, (1 << 22) // (16 * N * N))      # a few MB at a time: the cache, no faults
        M = np.empty((block, N, N), complex)
        for a in range(0, len(pairs), block):
            r, f = pairs[a:a + block].T
            m = M[:len(r)]
            m[:] = base[f]
            for l, j in enumerate(self.link_column):   # C diag(F) S: S[l] is the unit row e_j
                m[:, :, j] += F[r, f, l][:, None] * self.C[None, :, l]
            with np.errstate(all="ignore"):
                try:
                    X = np.linalg.solve(m, np.broadcast_to(E, (len(r),) + E.shape))
                except np.linalg.LinAlgError:           # a singular one: solve one by one
                    X = np.full((len(r),) + E.shape, np.nan, complex)
                    for i in range(len(r)):
                        try:
                            X[i] = np.linalg.solve(m[i], E)
                        except np.linalg.LinAlgError:
                            pass
            out[r, f] = X[:, self.out, self.inp]
        return out

    def errors(self, rows: np.ndarray, fidx) -> np.ndarray:
        """The errors of ``rows`` at grid indices ``fidx``, shape (n, nf', nch); a non-finite
        gain is an infinite error."""
        fidx = np.asarray(fidx)
        tab = self._tab[:, :, fidx]
        F = tab[self.slot_of_link[None, :], np.asarray(rows)[:, self.slot_of_link]]
        F = np.swapaxes(F, 1, 2)                                             # (n, nf', L)
        Wa = self.gains(F, fidx)
        We, d = self.We[fidx][None], self.d[fidx][None]
        with np.errstate(all="ignore"):
            e = (np.abs(np.abs(Wa) - np.abs(We)) if self.metric == "modulus"
                 else np.abs(Wa - We)) / d
        return np.where(np.isfinite(e), e, np.inf)

    def max_error(self, row) -> tuple[float, float]:
        """Largest error of one row over the grid and the channels, and where (Hz)."""
        nf = len(self.f_hz)
        e = np.concatenate([self.errors(np.asarray(row)[None], np.arange(a, min(a + 512, nf)))[0]
                            for a in range(0, nf, 512)])
        i = np.unravel_index(np.argmax(e), e.shape)
        return float(e[i]), float(self.f_hz[i[0]])

    # -- the refutation --
    def refute(self, rows: np.ndarray, n_witnesses: int = 12, coarse: int = 8) -> Refutation:
        """Show every row of ``rows`` fails at some grid frequency (module docstring).

        Stages per block of rows: the ``n_witnesses`` most successful witnesses one at a time;
        for the survivors every ``coarse``-th grid point; then the whole grid.  A row is
        refuted at the grid point of its largest error in the stage that refuted it."""
        rows = np.asarray(rows)
        nf = len(self.f_hz)
        witness = np.full(len(rows), -1)
        worst = np.full(len(rows), np.nan)
        kills: dict[int, int] = {int(i): 0 for i in np.abs(self.We).argmax(axis=0)}
        full, solves = 0, 0
        chunk = 8 * _MATRICES
        grids = [np.unique(np.r_[np.arange(0, nf, coarse), nf - 1]), np.arange(nf)]
        for a in range(0, len(rows), chunk):
            open_ = np.arange(a, min(a + chunk, len(rows)))
            for f in sorted(kills, key=kills.get, reverse=True)[:n_witnesses]:
                if not len(open_):
                    break
                e = self.errors(rows[open_], [f])[:, 0].max(axis=1)
                solves += len(open_)
                bad = e > self.tolerance
                witness[open_[bad]], worst[open_[bad]] = f, e[bad]
                kills[f] += int(bad.sum())
                open_ = open_[~bad]
            for grid in grids:                        # the survivors: coarse, then whole grid
                if grid is grids[-1]:
                    full += len(open_)
                per = max(1, _MATRICES // len(grid))
                left = []
                for b in range(0, len(open_), per):
                    idx = open_[b:b + per]
                    e = self.errors(rows[idx], grid).max(axis=2)             # (n, nf')
                    solves += e.size
                    arg = e.argmax(axis=1)
                    top = e[np.arange(len(idx)), arg]
                    bad = top > self.tolerance
                    witness[idx[bad]], worst[idx[bad]] = grid[arg[bad]], top[bad]
                    for f in grid[arg[bad]]:
                        kills[int(f)] = kills.get(int(f), 0) + 1
                    left.append(idx[~bad])
                open_ = np.concatenate(left) if left else open_[:0]
        order = tuple(sorted(kills, key=kills.get, reverse=True))
        return Refutation(witness, worst, full, solves, order)
