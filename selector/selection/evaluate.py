"""Fast scoring of approximant combinations: a rank-``L`` update of one reference solve.

One concept, the low-rank evaluator (:class:`LowRankEvaluator`): the reference solve, the
Woodbury scoring of many rows and the refinement of one.

The approximants enter the model only through the ``L`` link factors (paper eqs. 5-7, 10-11),

    M_F(s) = s D + B + C diag(F(s)) S = M_ref(s) + C diag(F - F_ref) S,

so with ``X_ref = M_ref^-1 E`` and ``P_ref = M_ref^-1 C`` solved once per frequency, the
Woodbury identity gives every combination's gains from an ``L x L`` solve per frequency:

    W = X_o - P_o Δ (I + G Δ)^-1 Y,     G = S P_ref,  Y = S X_ref,  Δ = diag(F - F_ref).

(``(Δ^-1 + G)^-1 = Δ (I + G Δ)^-1``, so Δ need not be invertible: a link whose factor equals
the reference has ``Δ_l = 0``.)  The reference is the *exact* delayed model ``F_ref = e^{-sτ}``:
unlike the delay-free ``jωD + B`` -- singular when an algebraic row carries only delayed terms --
it is regular on the whole ``jω`` axis whenever the engine is stable, and it is checked.

:class:`LowRankEvaluator` batches that formula over combinations x frequencies in numpy.
:func:`naive_gains` is the reference implementation (assemble ``M`` per combination, full
``N x N`` solve at every frequency) used by the tests and the benchmark.

The error metric is :func:`selector.spec.relative_error` (``modulus``, the paper's, or
``complex``, relative to ``d = max(|W_e|, floor * max|W_e|)`` per channel).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from .. import linalg
from ..analysis.frequency import link_factors, response, solve as frequency_solve
from ..errors import InputError, NumericalError
from ..model import Engine, Link
from ..spec import METRICS, error_denominator, relative_error

__all__ = ["band_grid", "Slot", "slots_of", "reference_solve", "LowRankEvaluator",
           "naive_gains", "naive_max_error"]

#: elements of the largest ``(combinations, frequencies, L, L)`` block built at once.
_BLOCK = 1 << 21

#: reciprocal condition below which the delays-dropped reference is not used for screening.
_DROPPED_RCOND = 1e-8

# Most bytes of the refinements' solved points one evaluator keeps (then it forgets them).
_MEMO_BYTES = 32 << 20
#: Most refined rows an evaluator remembers (a few arrays of channels each).
_ROWS_HELD = 4096


# --- band grid ---------------------------------------------------------------------------------
def band_grid(fmax: float, n_linear: int = 500, n_log: int = 250, decades: float = 3.0) -> np.ndarray:
    """Frequencies (Hz) on ``(0, fmax]``: the union of a linear and a logarithmic grid.

    Why mixed: the linear part (spacing ``fmax/n_linear``, 0.1 Hz at 50 Hz) resolves resonance
    peaks of the gains anywhere in the band -- a mode ``f_r`` with damping ratio ``ζ`` has a
    half-power width ``2ζ f_r``, so it carries >= 3 points when ``ζ f_r >= 1.5 fmax/n_linear``;
    the logarithmic part (``n_log`` points over ``decades`` decades, ratio 1.028) keeps the same
    *relative* resolution at low frequency, where a linear grid is coarse compared to ``f``
    (feed-line modes of a few Hz).  Below ``fmax 10^-decades`` nothing happens: every
    approximant has ``F(0) = 1`` like ``e^0``, so every error curve starts from 0 at ``f = 0``
    and grows like ``f``.  Grid maxima are then refined (:meth:`LowRankEvaluator.refine`).
    """
    if not (np.isfinite(fmax) and fmax > 0):
        raise InputError(f"fmax must be a positive number of Hz, got {fmax!r}")
    lin = np.linspace(fmax / n_linear, fmax, n_linear)
    log = np.geomspace(fmax * 10.0 ** -decades, fmax, n_log)
    f = np.unique(np.concatenate([lin, log]))
    # merge near-duplicates (the two grids share fmax and may nearly share points)
    keep = np.concatenate([[True], np.diff(f) > 1e-9 * fmax])
    return f[keep]


# --- slots: what one choice applies to --------------------------------------------------------
@dataclass(frozen=True)
class Slot:
    """One independent choice of the search: a delay (all its links) or, ``--per-link``, a link.

    Attributes
    ----------
    key : str or Link
        Key of the selection map (delay name, or ``Link`` for a per-link choice).
    links : tuple of int
        Columns of ``C`` the choice applies to.
    tau : float
        The delay (s); all links of a slot share it.
    """

    key: str | Link
    links: tuple[int, ...]
    tau: float

    @property
    def delay(self) -> str:
        return self.key.delay if isinstance(self.key, Link) else self.key

    @property
    def label(self) -> str:
        """User-facing name: ``tau22`` or ``tau22[G220]`` for a link."""
        return f"{self.key.delay}[{self.key.variable}]" if isinstance(self.key, Link) else self.key


def slots_of(engine: Engine, per_link: bool = False) -> tuple[Slot, ...]:
    """The slots of an engine: one per used delay (file order), or one per link."""
    taus = engine.link_tau
    if per_link:
        return tuple(Slot(link, (i,), float(taus[i])) for i, link in enumerate(engine.links))
    out = []
    for name, tau in engine.delays.items():
        idx = engine.links_of(name)
        if idx:
            out.append(Slot(name, idx, float(tau)))
    return tuple(out)


def _channel_indices(engine: Engine, channels: Sequence[str] | None):
    names = tuple(engine.channels) if channels is None else tuple(channels)
    if not names:
        raise InputError(f"{engine.source or engine.name}: the model has no channels to score "
                         "(add a 'channels:' block)")
    out, inp = [], []
    for name in names:
        if name not in engine.channels:
            raise InputError(f"{engine.source or engine.name}: unknown channel '{name}'")
        ch = engine.channels[name]
        if ch.output not in engine.variables or ch.input not in engine.inputs:
            raise InputError(f"{engine.source or engine.name}: channel '{name}' needs a variable "
                             f"output and an input, got {ch.output}/{ch.input}")
        out.append(engine.variables.index(ch.output))
        inp.append(engine.inputs.index(ch.input))
    return names, np.array(out, int), np.array(inp, int)


def reference_solve(engine: Engine, f_hz, check: bool = True, rows=None,
                    memo: dict | None = None) -> np.ndarray:
    """``[X_ref | P_ref] = M(jw)^-1 [E | C]`` of the exact delayed model, shape (nf, N, K + L).

    The expensive step of :class:`LowRankEvaluator` (one :func:`selector.analysis.frequency.solve`,
    streamed in blocks of frequencies, checked for near-singular frequencies unless ``check`` is
    false); ``rows`` keeps only those rows (the evaluator needs the channel outputs and the
    delayed variables: memory ``nf x rows x (K + L)``, not ``nf x N x (K + L)``).  Its
    ``solve=`` keyword accepts a drop-in replacement ``solve(engine, f_hz, check=)`` returning
    all ``N`` rows (:mod:`selector.batch` passes a cached one).  ``memo`` (frequency -> its
    rows, always the same ``rows``) keeps the solved points: only the new ones are solved (each
    point is solved on its own, so a remembered one is the same to the last bit).
    """
    f = np.asarray(f_hz, dtype=float).ravel()
    if memo is not None:
        todo = [x for x in dict.fromkeys(f.tolist()) if x not in memo]
        if todo:
            memo.update(zip(todo, reference_solve(engine, todo, check, rows)))
        return np.stack([memo[x] for x in f.tolist()])
    s = 2j * np.pi * f
    rhs = np.concatenate([engine.E, engine.C], axis=1).astype(complex)
    return frequency_solve(engine, s, link_factors(engine, s), rhs, check=check, rows=rows)


# --- the evaluator ----------------------------------------------------------------------------
def local_maxima(ec: np.ndarray, level: float, top: int) -> np.ndarray:
    """Grid positions of the local maxima of the curve ``ec`` above ``level``, the ``top``
    highest first.

    Examples
    --------
    >>> local_maxima(np.array([0., 2., 1., 3., 0.]), 0.5, 5).tolist()
    [3, 1]
    """
    left = np.concatenate([[-np.inf], ec[:-1]])
    right = np.concatenate([ec[1:], [-np.inf]])
    loc = np.flatnonzero((ec >= left) & (ec >= right) & (ec > level))
    return loc[np.argsort(ec[loc])[::-1][:top]]


def _check_tables_fit(engine: Engine, nf: int, rows: int) -> None:
    """Refuse a model whose evaluator tables cannot be held: the reference solve's rows of the
    channel outputs and delayed variables, ``nf x rows x (K + L)`` complex numbers, and their
    ``G`` block beside them (``nf x L x L``) are kept whole (quadratic in the links, outside the
    memory budget of the streamed work); more than the machine's memory fails at allocation."""
    k, L = engine.E.shape[1], engine.n_links
    need = 16 * nf * (rows * (k + L) + L * (L + 2 * len(engine.channels)))
    have = linalg.physical_memory()
    if have is not None and need > have:
        raise InputError(
            f"{engine.source or engine.name}: scoring {L} delay links needs "
            f"{need / 2**30:.3g} GiB of tables ({nf} frequencies x {rows} rows x {k + L} "
            f"columns, and {L} x {L} per frequency), more than the {have / 2**30:.3g} GiB of "
            "memory here: the tables grow with the square of the links (a variable delayed by "
            "one delay in many equations is one link)")


class LowRankEvaluator:
    """Channel gains and errors of many approximant combinations at once (rank-L update).

    Parameters
    ----------
    engine : Engine
    f_hz : array_like
        Frequencies (Hz), e.g. :func:`band_grid`.
    slots : sequence of Slot
        The independent choices (:func:`slots_of`).
    candidates : sequence of sequences of Approximant
        ``candidates[i]`` are the candidate approximants of slot ``i`` (objects with
        ``.response(x) = F(jx)``); a combination is a row of candidate indices.
    reference : None or Approximant
        None: score against the exact delayed model; else against every link replaced by this
        approximant (``--reference pade:N``).
    metric : {"modulus", "complex"}
    floor : float
        Error denominator ``max(|W_e|, floor * peak)``, ``peak = max |W_e|`` on the grid.
    channels : sequence of str, optional
        Channel names (default: all of the engine's).
    peak : ndarray, optional
        Per-channel ``max|W_e|`` to use in the floor (default: from this grid); refinement
        grids pass the main grid's so that both score alike.
    solve : callable, optional
        ``solve(engine, f_hz, check=) -> [X_ref | P_ref]``, default :func:`reference_solve`
        (a cached replacement: :mod:`selector.batch`).
    """

    def __init__(self, engine: Engine, f_hz, slots: Sequence[Slot], candidates, *,
                 reference=None, metric: str = "modulus", floor: float = 0.0,
                 channels: Sequence[str] | None = None, peak: np.ndarray | None = None,
                 check: bool = True, solve=None, memo: dict | None = None):
        if metric not in METRICS:
            raise InputError(f"metric must be one of {', '.join(METRICS)}, got {metric!r}")
        if not (np.isfinite(floor) and 0.0 <= floor < 1.0):
            raise InputError(f"floor must be a fraction in [0, 1), got {floor!r}")
        self.engine, self.slots, self.metric, self.floor = engine, tuple(slots), metric, float(floor)
        self.reference = reference
        self.f_hz = np.asarray(f_hz, dtype=float).ravel()
        self.channels, o, k = _channel_indices(engine, channels)
        w = 2 * np.pi * self.f_hz
        s = 1j * w
        self.n_links = engine.n_links

        # One exact solve per frequency: [X_ref | P_ref] = M_ref^-1 [E | C].
        j = engine.link_variable_index
        need, pos = np.unique(np.concatenate([o, j]), return_inverse=True)
        _check_tables_fit(engine, len(self.f_hz), len(need))
        if solve is None:
            XP = reference_solve(engine, self.f_hz, check=check, rows=need, memo=memo)
        else:
            XP = solve(engine, self.f_hz, check=check)[:, need]
        o, j = pos[:len(o)], pos[len(o):]                       # rows of XP
        X, P = XP[..., :engine.E.shape[1]], XP[..., engine.E.shape[1]:]
        self._Xo = X[:, o, k]                                   # (nf, nch)
        self._Po = P[:, o, :]                                   # (nf, nch, L)
        self._G = P[:, j, :]                                    # (nf, L, L) = S P_ref
        self._Y = X[:, j, :][:, :, k]                           # (nf, L, nch) = S X_ref
        tau = engine.link_tau
        self._Fref = np.exp(-s[:, None] * tau[None, :])         # (nf, L)
        #: the refinements' solved points (:meth:`refine`), shared by :meth:`with_candidates`
        self._refined_points: dict = {}
        #: the refinements done (approximants per slot, settings) -> (maxima, where), shared too
        self._refined_rows: dict = {}

        self._set_candidates(candidates)

        # Reference gains W_e.
        if reference is None:
            self.We = self._Xo.copy()
        else:
            dref = np.asarray(reference.response(w[:, None] * tau[None, :]), complex) - self._Fref
            self.We = self._woodbury(dref[None], slice(None))[0]
        mag = np.abs(self.We)
        if peak is None:
            zero = np.flatnonzero(~(mag.max(axis=0) > 0) & np.all(np.isfinite(self.We), axis=0))
            if zero.size:
                ch = engine.channels[self.channels[zero[0]]]
                raise InputError(
                    f"{engine.source or engine.name}: channel '{ch.name}' ({ch.output} / "
                    f"{ch.input}) has a gain that is identically zero on the band: its input "
                    f"'{ch.input}' does not reach its output '{ch.output}' (no relative error "
                    "can be scored; remove the channel or check the equations)")
        self.peak = mag.max(axis=0) if peak is None else np.asarray(peak, float)
        #: error denominator ``d = max(|W_e|, floor * peak)`` per frequency and channel
        self.denom = error_denominator(mag, self.floor, self.peak[None, :])
        if not np.all(self.denom > 0):
            i, c = np.argwhere(~(self.denom > 0))[0]
            raise NumericalError(f"{engine.source or engine.name}: reference gain "
                                 f"{self.channels[c]} is zero at f = {self.f_hz[i]:.6g} Hz; "
                                 "score relative to the peak gain (a floor > 0)")

    def _set_candidates(self, candidates):
        """Δ tables: slot i, candidate c -> F_c(jωτ_i) - e^{-jωτ_i}, padded to (n_slots, cmax, nf)."""
        self.candidates = tuple(tuple(c) for c in candidates)
        if len(self.candidates) != len(self.slots):
            raise ValueError("one candidate list per slot")
        w = 2 * np.pi * self.f_hz
        x = w[None, :] * np.array([sl.tau for sl in self.slots])[:, None]   # (n_slots, nf)
        cmax = max((len(c) for c in self.candidates), default=1)
        self._dtab = np.zeros((len(self.slots), max(cmax, 1), len(w)), complex)
        # each approximant once, on the x of every slot offering it (the common candidates are
        # offered by all): elementwise, so the same numbers from a fraction of the calls
        offers: dict[int, tuple] = {}
        for i, cands in enumerate(self.candidates):
            for c, a in enumerate(cands):
                offers.setdefault(id(a), (a, []))[1].append((i, c))
        for a, at in offers.values():
            i, c = np.array(at).T
            resp = np.asarray(a.response(x[i].ravel()), complex).reshape(len(i), -1)
            self._dtab[i, c] = resp - np.exp(-1j * x[i])
        self._slot_of_link = np.full(self.n_links, -1, int)
        for i, sl in enumerate(self.slots):
            self._slot_of_link[list(sl.links)] = i
        self._free = self._slot_of_link < 0          # links not in any slot: stay exact
        self._dropped = None                         # see _dropped_reference

    # -- construction helpers --
    def with_candidates(self, candidates) -> "LowRankEvaluator":
        """The same evaluator (grid, reference solve, reference gains, floor) with other
        candidate lists: only the Δ tables are rebuilt, no new reference solve."""
        ev = copy.copy(self)
        ev._set_candidates(candidates)
        return ev

    def at(self, f_hz) -> "LowRankEvaluator":
        """The same evaluator (slots, candidates, metric, floor peak) at other frequencies."""
        return LowRankEvaluator(self.engine, f_hz, self.slots, self.candidates,
                                reference=self.reference, metric=self.metric, floor=self.floor,
                                channels=self.channels, peak=self.peak)

    @property
    def n_slots(self) -> int:
        return len(self.slots)

    # -- the rank-L formula --
    def _delta(self, choice: np.ndarray, idx) -> np.ndarray:
        """Δ of each combination, shape (nc, nf', L); exact (0) for links outside every slot."""
        sl = np.where(self._free, 0, self._slot_of_link)
        tab = self._dtab if isinstance(idx, slice) and idx == slice(None) else self._dtab[..., idx]
        d = tab[sl[None, :], choice[:, sl]]                      # (nc, L, nf')
        if self._free.any():
            d[:, self._free, :] = 0.0
        return np.swapaxes(d, 1, 2)

    def _woodbury(self, delta: np.ndarray, idx, links=None) -> np.ndarray:
        """``W = X_o - P_o Δ (I + G Δ)^-1 Y`` for Δ of shape (nc, nf', L) -> (nc, nf', nch).

        With ``links`` (k indices) Δ is (nc, nf', k), nonzero on those links only (the others
        at their exact delay): the same formula on the k x k block."""
        G, Y, Xo, Po = self._G[idx], self._Y[idx], self._Xo[idx], self._Po[idx]
        if links is not None:
            links = np.asarray(links, int)
            G, Y, Po = G[:, links][:, :, links], Y[:, links], Po[:, :, links]
        nc, nf, L = delta.shape
        A = G[None] * delta[:, :, None, :]                       # G Δ (scales columns)
        A[..., np.arange(L), np.arange(L)] += 1.0
        Z = np.linalg.solve(A, np.broadcast_to(Y[None], (nc,) + Y.shape))   # (nc, nf', L, nch)
        return Xo[None] - np.einsum("fcl,nflc->nfc", Po, delta[..., None] * Z)

    def slot_errors(self, idx=slice(None)) -> np.ndarray:
        """Error of every slot's candidates alone: slot ``i`` approximated by candidate ``c``,
        every other link at its exact delay.

        The maximum over channels and the frequencies ``idx`` of the metric's error, shape
        (n_slots, cmax) (inf for padding and where the gains are not finite).  A heuristic
        input of the upper-bound search (an error budget per delay,
        :mod:`.algorithms.milp.search`): errors of several slots need not add up.
        """
        tab = self._dtab[..., idx]
        We, den = self.We[idx][None], self.denom[idx][None]
        out = np.full(tab.shape[:2], np.inf)
        for i, sl in enumerate(self.slots):
            nc, links = len(self.candidates[i]), list(sl.links)
            if not nc or not links:
                continue
            d = np.repeat(tab[i, :nc, :, None], len(links), axis=2)        # (nc, nf', k)
            try:
                e = relative_error(self._woodbury(d, idx, links), We, den, self.metric)
                e = e.reshape(nc, -1).max(axis=1)
            except np.linalg.LinAlgError:       # some candidate has a pole on the axis: inf
                e = np.array([self._slot_error(d[c:c + 1], idx, links, We, den)
                              for c in range(nc)])
            out[i, :nc] = np.where(np.isfinite(e), e, np.inf)
        return out

    def _slot_error(self, d, idx, links, We, den) -> float:
        try:
            return float(relative_error(self._woodbury(d, idx, links), We, den,
                                        self.metric).max())
        except np.linalg.LinAlgError:
            return np.inf

    def _chunks(self, n: int, nf: int):
        step = max(1, _BLOCK // max(1, nf * self.n_links * self.n_links))
        for a in range(0, n, step):
            yield slice(a, min(n, a + step))

    def gains(self, choice, idx=slice(None)) -> np.ndarray:
        """Approximated channel gains, shape (nc, nf', nch), for rows of candidate indices."""
        choice = np.atleast_2d(np.asarray(choice, int))
        nf = len(self.f_hz[idx])
        out = np.empty((len(choice), nf, len(self.channels)), complex)
        for c in self._chunks(len(choice), nf):
            out[c] = self._woodbury(self._delta(choice[c], idx), idx)
        return out

    def errors(self, choice, idx=slice(None)) -> np.ndarray:
        """Pointwise errors of the metric, shape (nc, nf', nch); non-finite gains -> inf."""
        choice = np.atleast_2d(np.asarray(choice, int))
        nf = len(self.f_hz[idx])
        out = np.empty((len(choice), nf, len(self.channels)))
        We, den = self.We[idx][None], self.denom[idx][None]
        for c in self._chunks(len(choice), nf):
            try:
                W = self._woodbury(self._delta(choice[c], idx), idx)
            except np.linalg.LinAlgError:      # some combination has a pole on the jω axis
                W = np.concatenate([self._safe_gains(row, idx) for row in choice[c]])
            out[c] = relative_error(W, We, den, self.metric)
        return out

    def _safe_gains(self, row, idx):
        try:
            return self._woodbury(self._delta(row[None], idx), idx)
        except np.linalg.LinAlgError:
            return np.full((1, len(self.f_hz[idx]), len(self.channels)), np.inf, complex)

    # -- screening on a few frequencies: a sparse update of the delays-dropped reference --
    def _dropped_reference(self):
        """Woodbury quantities of the reference with every slot's delay dropped (``F = 1``).

        A combination differs from it only on the links whose candidate is not ``none`` -- at
        most ``cost`` links, usually far fewer than ``L`` at the low levels a scan proves -- so
        its gains at a frequency cost a ``k x k`` solve instead of ``L x L``:

            W = X0 - P0_S Δ''_S (I + G0_SS Δ''_S)^-1 Y0_S,   Δ''_l = F_l - 1,

        with ``[X0 | P0]`` the rows of ``M0^-1 [E | C]`` (``M0``: delays dropped) from one
        Woodbury step of the exact reference.  Where ``M0`` is ill-conditioned (a delay-free
        root near the axis) the frequency is not screened this way (``ok`` False).
        """
        if getattr(self, "_dropped", None) is None:
            d0 = np.where(self._free[None, :], 0.0, 1.0 - self._Fref)          # (nf, L)
            X0, P0, G0, Y0, rc = self.shifted_reference(d0)
            none = [next((c for c, a in enumerate(cands) if a.name == "none"), -1)
                    for cands in self.candidates]
            ok = (rc > _DROPPED_RCOND) & np.all(np.isfinite(X0), axis=1) & (min(none) >= 0)
            self._dropped = (X0, P0, G0, Y0, ok, np.array(none))
        return self._dropped

    def shifted_reference(self, d0: np.ndarray, idx=slice(None)):
        """The Woodbury quantities of another reference, ``F_ref + d0`` on every link.

        One Woodbury step from the exact reference: with ``A = I + G diag(d0)``,

            X' = X_o - P_o d0 A^-1 Y,   P' = P_o - P_o d0 A^-1 G,
            Y' = Y - G d0 A^-1 Y,       G' = G - G d0 A^-1 G,

        so that a combination's gains are ``W = X' - P' Δ' (I + G' Δ')^-1 Y'`` with
        ``Δ' = diag(F - F_ref - d0)``.  ``d0`` has shape (nf', L) (0 on a link: that link's
        reference stays exact), on the frequencies ``idx`` of the grid.

        Returns
        -------
        X, P, G, Y : ndarray
            Shapes (nf', nch), (nf', nch, L), (nf', L, L), (nf', L, nch).
        rcond : ndarray (nf',)
            Reciprocal condition of ``A`` per frequency (:func:`selector.linalg.solve`); the
            shifted reference is trustworthy only where it is not small.
        """
        G0, Y0, Xo, Po = self._G[idx], self._Y[idx], self._Xo[idx], self._Po[idx]
        A = G0 * d0[:, None, :]
        A[..., np.arange(self.n_links), np.arange(self.n_links)] += 1.0
        nch = Y0.shape[2]
        sol, rc = linalg.solve(A, np.concatenate([Y0, G0], axis=2))
        AY, AG = sol[..., :nch], sol[..., nch:]
        X = Xo - np.einsum("fcl,fl,flc->fc", Po, d0, AY)
        P = Po - np.einsum("fcl,fl,flm->fcm", Po, d0, AG)
        Y = Y0 - np.einsum("flm,fm,fmk->flk", G0, d0, AY)
        G = G0 - np.einsum("flm,fm,fmn->fln", G0, d0, AG)
        return X, P, G, Y, rc

    def screen_max_errors(self, choice, idx):
        """:meth:`max_errors` on a frequency subset ``idx`` for screening, computed as a sparse
        update of the delays-dropped reference (:meth:`_dropped_reference`) where that is
        cheaper and well-conditioned; the same numbers up to rounding."""
        choice = np.atleast_2d(np.asarray(choice, int))
        X0, P0, G0, Y0, ok, none = self._dropped_reference()
        idx = np.asarray(idx)
        if not ok[idx].all() or not len(choice):
            return self.max_errors(choice, idx)
        sl = self._slot_of_link
        live = (choice != none[None, :])[:, np.where(self._free, 0, sl)] & ~self._free[None, :]
        k = live.sum(axis=1)
        if k.mean() > 0.6 * self.n_links:
            return self.max_errors(choice, idx)
        We, den = self.We[idx], self.denom[idx]
        nf, L = len(idx), self.n_links
        # the blocks of each row gathered by one flat index into flat copies (row (f, l) of
        # Y0 and P0^T, entry (f, l, m) of G0): 3x faster than a fancy index per axis
        X0, G0 = X0[idx], G0[idx].reshape(-1)
        Y0, P0 = Y0[idx].reshape(nf * L, -1), np.swapaxes(P0[idx], 1, 2).reshape(nf * L, -1)
        dt = self._dtab[..., idx]                                                  # (ns, c, nf')
        dt = dt - dt[np.arange(len(none)), none][:, None, :]                       # F - 1
        e = np.empty((len(choice), nf, len(self.channels)))
        for kk in np.unique(k):
            rows = np.flatnonzero(k == kk)
            if kk == 0:
                e[rows] = relative_error(X0, We, den, self.metric)[None]
                continue
            S = np.nonzero(live[rows])[1].reshape(len(rows), kk)    # (n, k) live links, in order
            slot = sl[S]
            d = np.swapaxes(dt[slot, choice[rows[:, None], slot]], 1, 2)           # (n, nf', k)
            fl = (np.arange(nf) * L)[None, :, None] + S[:, None, :]               # (n, nf', k)
            A = G0[(fl * L)[..., None] + S[:, None, None, :]] * d[:, :, None, :]
            A[..., np.arange(kk), np.arange(kk)] += 1.0
            Ys, Ps = Y0[fl], P0[fl]                                               # (n, nf', k, nch)
            try:
                Z = np.linalg.solve(A, Ys)
            except np.linalg.LinAlgError:                 # a pole on the axis: exact path
                e[rows] = self.errors(choice[rows], idx)
                continue
            W = X0[None] - np.einsum("nfkc,nfk,nfkc->nfc", Ps, d, Z)
            e[rows] = relative_error(W, We[None], den[None], self.metric)
        arg = e.argmax(axis=1)
        per = np.take_along_axis(e, arg[:, None, :], axis=1)[:, 0, :]
        return per.max(axis=1), per, arg

    def max_errors(self, choice, idx=slice(None)):
        """Grid maxima: ``(max over channels (nc,), per channel (nc, nch), argmax index (nc, nch))``.

        ``idx`` restricts to a subset of the grid; any subset's maximum is a lower bound of the
        full curve's, which is what makes screening on a few frequencies safe.
        """
        e = self.errors(choice, idx)
        arg = e.argmax(axis=1)
        per = np.take_along_axis(e, arg[:, None, :], axis=1)[:, 0, :]
        return per.max(axis=1), per, arg

    def refine(self, row, rounds: int = 4, points: int = 13, peaks: int = 3):
        """True maxima of the continuous error curves of one combination, per channel.

        Local maxima of the grid curve (the ``peaks`` highest per channel) are bracketed by their
        neighbours and zoomed ``rounds`` times on ``points`` sub-points (each round shrinks the
        bracket ``(points - 1)/2``-fold), i.e. local dense re-gridding with fresh exact solves.

        Returns
        -------
        per_channel : ndarray (nch,)
            Maxima (never below the grid maxima).
        at_hz : ndarray (nch,)
            Where.
        """
        return self.refine_many(np.asarray(row, int)[None], rounds, points, peaks)[0]

    def refine_many(self, rows, rounds: int = 4, points: int = 13, peaks: int = 3):
        """:meth:`refine` of several combinations at once: ``[(per_channel, at_hz), ...]``.

        The rows zoom in lockstep, each round's new points of all of them solved together (a
        point's values do not depend on the points beside it: the same numbers as one
        :meth:`refine` each, at a fraction of the calls)."""
        rows = np.asarray(rows, int).reshape(-1, len(self.slots))
        # a set refined before (the search's level 0 is a comparison too) is not zoomed again:
        # its result is its own, whatever was refined beside it
        done = self._refined_rows
        keys = [(tuple(self.candidates[i][c] for i, c in enumerate(r)), rounds, points, peaks)
                for r in rows]
        todo = list(dict.fromkeys(key for key in keys if key not in done))     # each set once
        found = dict(zip(todo, self._zoom(rows[[keys.index(key) for key in todo]], rounds,
                                          points, peaks))) if todo else {}
        if len(done) < _ROWS_HELD:
            done.update(found)
        # the caller's copies: what it changes is not remembered
        return [tuple(x.copy() for x in (found.get(key) or done[key])) for key in keys]

    def _zoom(self, rows, rounds: int, points: int, peaks: int):
        """:meth:`refine_many` without the memory of rows done."""
        f = self.f_hz
        zooms, out = [], []                     # (row, channels, lo, hi) of rows with brackets
        for r, e in zip(rows, self.errors(rows)):                      # e: (nf, nch)
            best, at = e.max(axis=0), f[e.argmax(axis=0)]
            out.append((best, at))
            brackets = []                                              # (channel, lo, hi)
            for c in range(e.shape[1]):
                ec = e[:, c]
                if not np.isfinite(ec).all():
                    continue
                for i in local_maxima(ec, -np.inf, peaks):
                    brackets.append((c, f[i - 1] if i > 0 else 0.5 * f[0],
                                     f[i + 1] if i + 1 < len(f) else f[-1]))
            if brackets:
                ch, lo, hi = (np.array(v) for v in zip(*brackets))
                zooms.append((len(out) - 1, r, ch, lo, hi))
        if not zooms:
            return out
        # one candidate list per slot: the rows' own candidates; ``pick`` their indices there
        only = [sorted({int(r[i]) for _, r, *_ in zooms}) for i in range(len(self.slots))]
        pick = np.array([[only[i].index(int(r[i])) for i in range(len(only))]
                         for _, r, *_ in zooms]).reshape(len(zooms), len(only))
        cands = [[self.candidates[i][c] for c in o] for i, o in enumerate(only)]
        t = np.linspace(0.0, 1.0, points)
        for _ in range(rounds):
            pts = [lo[:, None] + (hi - lo)[:, None] * t[None, :] for _, _, _, lo, hi in zooms]
            # channels peak at the same frequencies: each distinct point solved once
            fu = np.unique(np.concatenate([p.ravel() for p in pts]))
            # rows whose peaks sit at the same grid points zoom through the same points first
            # (a third of a demo's refinement points): those are solved once per evaluator
            memo = self._refined_points
            if memo and len(memo) * next(iter(memo.values())).nbytes > _MEMO_BYTES:
                memo.clear()
            sub = LowRankEvaluator(self.engine, fu, self.slots, cands,
                                   reference=self.reference, metric=self.metric,
                                   floor=self.floor, channels=self.channels, peak=self.peak,
                                   check=False, memo=memo)
            for z, ((k, row, ch, lo, hi), p, choice) in enumerate(zip(zooms, pts, pick)):
                mine, inv = np.unique(p.ravel(), return_inverse=True)
                ep = sub.errors(choice, np.searchsorted(fu, mine))[0][inv]
                ep = ep.reshape(len(ch), points, -1)[np.arange(len(ch)), :, ch]
                j = ep.argmax(axis=1)
                val = ep[np.arange(len(ch)), j]
                fk = p[np.arange(len(ch)), j]
                best, at = out[k]
                for c in range(len(best)):
                    m = ch == c
                    if m.any():
                        i = np.flatnonzero(m)[val[m].argmax()]
                        if val[i] > best[c]:
                            best[c], at[c] = val[i], fk[i]
                step = (hi - lo) / (points - 1)
                zooms[z] = (k, row, ch, np.maximum(fk - step, lo), np.minimum(fk + step, hi))
        return out


# --- the naive reference evaluator ------------------------------------------------------------
def naive_gains(engine: Engine, f_hz, selection: Mapping | None = None,
                channels: Sequence[str] | None = None) -> np.ndarray:
    """Channel gains, shape (nf, nch), by assembling the full ``M`` and an ``N x N`` solve per
    frequency (:func:`selector.analysis.frequency.response`: the baseline the low-rank evaluator
    is checked and benchmarked against).

    ``selection`` maps delay names or ``Link``s to approximants (missing -> exact).
    """
    _, o, k = _channel_indices(engine, channels)
    X = response(engine, np.asarray(f_hz, float).ravel(), selection)
    return X[:, o, k]


def naive_max_error(engine: Engine, f_hz, selection: Mapping, reference: Mapping | None = None,
                    metric: str = "modulus", floor: float = 0.0) -> float:
    """Max error over the grid and channels of one selection, the naive way."""
    Wa = naive_gains(engine, f_hz, selection)
    We = naive_gains(engine, f_hz, reference)
    mag = np.abs(We)
    return float(relative_error(Wa, We, error_denominator(mag, floor, mag.max(axis=0)),
                                metric).max())
