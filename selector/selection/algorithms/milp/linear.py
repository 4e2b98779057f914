"""The linear model of the upper-bound search (:mod:`.search`): the error around a center.

Around a *center* set ``x0`` (gains ``W0``), every single-slot change ``(i, c)`` (slot ``i`` set
to candidate ``c``, the others kept) is scored EXACTLY at the *witness* frequencies in one
batched call of the evaluator, ``W_ic`` (the rank-L update ``W = X_o - P_o Δ (I + G Δ)^{-1} Y``
with ``Δ`` of the center but slot ``i``).  A set ``x`` changing several slots is predicted by
adding the single-change effects,

    modulus:  z(x) = |W(x)| - |W_e| ≈ (|W0| - |W_e|) + sum_i (|W_{i x_i}| - |W0|),
    complex:  z(x) =  W(x)  -  W_e  ≈ ( W0  -  W_e ) + sum_i ( W_{i x_i}  -  W0 ),

exact for every single change (a trust region of one slot is an exact 1-opt step on the
witness grid) and blind to the interactions of changed slots (the off-diagonal ``G Δ`` terms
of the Woodbury update): a first-order expansion in the changed ``Δ_i`` whose coefficients are
finite differences of the exact ``W``, not derivatives.  With one-hot binary variables
``x_ic`` it is linear: ``z(x) = z0 + sum_ic dz_ic x_ic``, and the error constraint
``|z| <= tol d`` becomes the linear rows of :mod:`.solve`.
"""

from __future__ import annotations

import numpy as np

from .exact import CHUNK

__all__ = ["LinearModel"]


class LinearModel:
    """Exact single-slot changes of a center set at the witness frequencies (module docstring).

    Parameters
    ----------
    search : State
        The search state (:class:`~.state.State`): ``parts``, ``valid`` and ``cost`` tables
        (n_slots, cmax), ``n``, ``metric``, ``tol``, ``cfg``, ``exact``, ``offer()``.
    center : array_like of int
        The center set ``x0`` (one candidate index per slot).
    fidx : list of ndarray of int
        Per part, the witness frequencies (grid indices).

    Attributes
    ----------
    avail : ndarray of bool (n_slots, cmax)
        Candidates on offer (the center's always).
    fidx, base, delta, den : list, one entry per part ``p``
        Witness grid indices; ``z0 = |W0| - |W_e|`` or ``W0 - W_e`` (nfw, nch); the single-change
        effects ``dz`` (n_slots, cmax, nfw, nch), 0 for the center's own candidate and for
        padding; the denominator ``d / scale`` (nfw, nch).
    """

    def __init__(self, search, center, fidx):
        self.S = search
        self.center = np.asarray(center, int)
        self._offer(search.offer())
        probe = search.cfg.probe
        if probe and any(len(f) > probe for f in fidx):
            # near-duplicate candidates (high orders all but exact on a short delay's band)
            # found on a few witness frequencies first: the rest is scored for one of each
            for k, f in enumerate(fidx):
                self.add(k, f[np.unique(np.linspace(0, len(f) - 1, min(len(f), probe)).astype(int))])
            self._offer(self.columns())
        for k, f in enumerate(fidx):
            self.add(k, f)

    def _offer(self, avail):
        """Restart the model with the candidates ``avail`` (n_slots, cmax) on offer."""
        self.avail = avail.copy()
        self.avail[np.arange(len(self.center)), self.center] = True
        sl, ca = np.nonzero(self.avail)
        keep = ca != self.center[sl]
        self._sl, self._ca = sl[keep], ca[keep]
        rows = np.repeat(self.center[None], len(self._sl), axis=0)
        rows[np.arange(len(self._sl)), self._sl] = self._ca
        self._rows = rows
        self.keep = None                 # MILP columns (columns()), per witness set
        self.fidx = [np.zeros(0, int) for _ in self.S.parts]
        self.base = [None] * len(self.S.parts)
        self.delta = [None] * len(self.S.parts)
        self.den = [None] * len(self.S.parts)

    def add(self, k: int, idx) -> bool:
        """Add grid indices ``idx`` of part ``k`` to the witness set; False when none is new."""
        idx = np.setdiff1d(np.asarray(idx, int), self.fidx[k])
        if not len(idx):
            return False
        S, p = self.S, self.S.parts[k]
        ev = p.evaluator
        self.keep = None
        rows = np.concatenate([self.center[None], self._rows])
        W = np.concatenate([ev.gains(rows[a:a + CHUNK][:, p.cols], idx)
                            for a in range(0, len(rows), CHUNK)])          # (1 + nr, nf', nch)
        S.exact.evaluated += len(rows)
        W0, Wc = W[0], W[1:]
        We = ev.We[idx]
        n, cmax = S.valid.shape
        if S.metric == "modulus":
            base = np.abs(W0) - np.abs(We)
            d = np.abs(Wc) - np.abs(W0)[None]
            dt = np.zeros((n, cmax) + base.shape)
        else:
            base = W0 - We
            d = Wc - W0[None]
            dt = np.zeros((n, cmax) + base.shape, complex)
        d = np.where(np.isfinite(d), d, 1e6 * np.abs(We).max())   # a singular change: forbidden
        dt[self._sl, self._ca] = d
        den = p.denom[idx] / p.scale
        if self.base[k] is None:
            self.fidx[k], self.base[k], self.delta[k], self.den[k] = idx, base, dt, den
        else:
            order = np.argsort(np.concatenate([self.fidx[k], idx]))
            self.fidx[k] = np.concatenate([self.fidx[k], idx])[order]
            self.base[k] = np.concatenate([self.base[k], base])[order]
            self.delta[k] = np.concatenate([self.delta[k], dt], axis=2)[:, :, order]
            self.den[k] = np.concatenate([self.den[k], den])[order]
        return True

    def predict_z(self, rows, k: int) -> np.ndarray:
        """Predicted ``|W| - |W_e|`` (modulus) or ``W - W_e`` (complex) of rows at part ``k``'s
        witness frequencies, (nr, nfw, nch)."""
        rows = np.atleast_2d(rows)
        return self._sum(k, np.broadcast_to(np.arange(rows.shape[1]), rows.shape), rows)

    def _sum(self, k: int, slots, cands) -> np.ndarray:
        """``base + sum_m delta[slots[:, m], cands[:, m]]`` for part ``k``, (nr, nfw, nch)."""
        out = np.empty((len(cands),) + self.base[k].shape, self.base[k].dtype)
        step = max(1, (1 << 22) // max(1, self.base[k].size * cands.shape[1]))
        for a in range(0, len(cands), step):
            out[a:a + step] = self.base[k][None] + \
                self.delta[k][slots[a:a + step], cands[a:a + step]].sum(axis=1)
        return out

    def predicted_max(self, rows) -> np.ndarray:
        """Predicted max scaled error of each row over every part's witness frequencies."""
        rows = np.atleast_2d(rows)
        return self.changes_max(np.broadcast_to(np.arange(rows.shape[1]), rows.shape), rows)

    def changes_max(self, slots, cands) -> np.ndarray:
        """Predicted max scaled error of the center with ``slots[r, m]`` set to ``cands[r, m]``."""
        if not len(cands):
            return np.zeros(0)
        out = np.zeros(len(cands))
        for k in range(len(self.S.parts)):
            step = max(1, (1 << 20) // max(1, self.base[k].size))
            for a in range(0, len(cands), step):
                e = np.abs(self._sum(k, slots[a:a + step], cands[a:a + step])) / self.den[k][None]
                out[a:a + step] = np.maximum(out[a:a + step], e.reshape(len(e), -1).max(axis=1))
        return out

    def columns(self) -> np.ndarray:
        """Candidates offered to the MILP, (n_slots, cmax) bool: per slot, a candidate is left
        out when a kept one of no larger cost changes every witness value by less than
        ``merge * tol`` (near duplicates: high orders that are all but exact on the band); the
        center's stays.  Cached until the witness set grows."""
        if self.keep is not None:
            return self.keep
        S = self.S
        keep = np.zeros(S.valid.shape, bool)
        d = np.concatenate([(self.delta[k] / self.den[k][None, None]).reshape(
            S.valid.shape + (-1,)) for k in range(len(S.parts))], axis=2)
        merge = S.cfg.merge * S.tol
        for i in range(S.n):
            cs = np.flatnonzero(self.avail[i])
            di = d[i, cs]
            diff = np.abs(di[:, None] - di[None]).max(axis=2)            # (C, C)
            cost = S.cost[i, cs]
            kept = np.zeros(len(cs), bool)
            # greedy in (cost, largest effect): a candidate stays unless a cheaper-or-equal
            # kept one is within the merge distance
            for j in np.lexsort((np.abs(di).max(axis=1), cost)):
                kept[j] = cs[j] == self.center[i] or not (
                    kept & (cost <= cost[j]) & (diff[j] <= merge)).any()
            keep[i, cs[kept]] = True
        self.keep = keep
        return keep
