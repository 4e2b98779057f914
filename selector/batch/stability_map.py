"""Stability maps (issue 25): the exact stability boundary in a plane of two parameters or
delays, beside the approximated models' boundaries.

One concept, the stability map of a plane (:class:`StabilityMap`): its grid verdicts, the
boundary curves, their displacements and the criterion built on them (:class:`MapCriterion`).

A *plane* (:class:`Plane`) is an engine file and two axes (:class:`MapAxis`: a ``parameters:``
entry of a YAML engine, or a delay; ``FROM:TO[:N]`` in numbers or percent of the engine file's
value, the sweep file's relative form).  On its grid of ``N_x x N_y`` points:

1. the **exact** model's spectral abscissa (the rightmost root of ``det M(s) = 0`` in the band's
   box ``|Im s| <= 1.2 * 2 pi fmax`` of :func:`~selector.analysis.roots.exact_roots`, and the
   verified right-half-plane roots at any frequency; NaN where the box holds no root: widen
   ``fmax`` to see the modes above it) and its verdict STABLE / UNSTABLE / NOT DECIDED (given
   only where certified, from every right-half-plane root, not only the band's), on the batch
   workers (:mod:`selector.executor`: loky processes, threads or a Dask cluster);
2. the **boundary** as curves: every grid edge whose ends have opposite certified verdicts holds
   a crossing; the crossing is refined by Newton on ``det M(j omega; x, y) = 0`` along the edge
   (two real equations in ``omega`` and the edge's position, started at the unstable end's
   crossing root) and continued in ``(omega, x, y)`` by pseudo-arclength
   (:mod:`selector.analysis.continuation`) to the edges of the plane: the crossing frequency
   along the curve comes with it.  A real root crossing at ``s = 0`` is the curve
   ``det M(0; x, y) = 0`` (one equation in the plane).  The determinant is normalized by
   Hadamard's bound on it (the product of the rows' norms of the entrywise moduli), so Newton's
   tolerances are scale-free;
3. the same for **approximated** models (a selection map: the selected set, the comparison
   sets): their verdict on the grid from the eigenvalues of the finite system
   (:func:`~selector.analysis.spectrum.approximated_eigenvalues`), their boundary from the same
   ``M`` with the rational link factors (:func:`selector.analysis.frequency.link_factors` and
   ``characteristic_matrix``: the one builder);
4. each approximated boundary's **displacement** from the exact one: the Hausdorff distance of
   the two sets of curves in the plane scaled to the unit square, in the max-norm -- so a
   displacement ``d`` means every point of either boundary is within ``d`` of each axis's range
   of the other (the components at the worst pair are reported too); and the grid points where
   the **verdicts disagree** (an exact NOT DECIDED point is not compared; an approximated
   verdict on the axis is a disagreement).

``F(0) = 1`` for every approximant, so a real-root boundary (``s = 0``) is the same for every
model; only the crossings at ``omega > 0`` move.  Grid edges whose two ends both have roots on
the right (two pairs crossing between them, or more) hold no seed: a boundary that enters and
leaves a cell between grid points is not seen (use a finer grid).

:class:`MapCriterion` makes it a selection criterion (``--map-tol``): a set passes when its
boundary is within the tolerance and it keeps the exact verdict at every grid point.
"""

from __future__ import annotations

import functools
import math
import time
from contextlib import ExitStack
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Mapping

import numpy as np

from .. import linalg
from ..analysis import continuation
from ..analysis.frequency import characteristic_matrix, link_factors
from ..analysis.roots import exact_roots
from ..analysis.spectrum import approximated_eigenvalues, approximated_stability
from ..arrays import frozen
from ..errors import InputError, NumericalError, show_value
from ..files import read_text
from ..model import Engine, load_engine
from ..model.yaml_file import parameter_values
from ..progress import as_progress
from ..selection import Comparisons, Limits, select
from ..spec import ScoringSpec, percent
from ..executor import DaskPool, JoblibPool, dask_client
from .runner import run_batch
from .sweep import Variant, engine_state

__all__ = ["MapAxis", "Plane", "BoundaryCurve", "Displacement", "ModelMap", "StabilityMap",
           "MapCriterion", "MapVerdict", "parse_axis", "exact_map", "approximated_map",
           "displacement", "run_map", "sweep_plane", "MAX_AXIS_POINTS", "MAP_FORMAT"]

#: Most grid points per axis (the grid's exact roots are the cost: ~0.5 s per point).
MAX_AXIS_POINTS = 201
#: Grid points per axis when ``N`` is not given.
DEFAULT_POINTS = 11
#: ``format`` of the JSON block ``map``.
MAP_FORMAT = "selector-map/1"
#: Verdict codes of the grids.
STABLE, UNSTABLE, NOT_DECIDED = 1, 0, -1
#: Densification of the curves for the displacement (scaled units).
_DENSE = 0.002


# --- the plane ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class MapAxis:
    """One axis of a map: a parameter (``kind`` ``"parameters"``) or a delay (``"delays"``)
    from ``lo`` to ``hi`` in ``n`` points (end points included); ``nominal`` is the engine
    file's value."""

    name: str
    kind: str
    lo: float
    hi: float
    n: int
    nominal: float

    @property
    def values(self) -> np.ndarray:
        return np.linspace(self.lo, self.hi, self.n)

    @property
    def span(self) -> float:
        return self.hi - self.lo

    def to_dict(self) -> dict:
        return {"name": self.name, "kind": self.kind[:-1], "from": self.lo, "to": self.hi,
                "n": self.n, "nominal": self.nominal, "values": self.values.tolist()}


def _value(text: str, nominal: float, what: str, term: str) -> float:
    # a percentage is read by the one reader of "%" (selector.spec.percent)
    share = percent(text)
    try:
        v = float(share)
        if not math.isfinite(v) or (share is not text and not v > 0):
            raise ValueError
        return v if share is text else nominal * v
    except ValueError:
        raise InputError(f"{what}: {term} must be a finite number or a positive percentage of "
                         f"the nominal value (80%), got {show_value(text)}") from None


def parse_axis(text: str, engine_file: str | Path, what: str = "map axis") -> MapAxis:
    """``NAME:FROM:TO[:N]`` of the engine file's parameters or delays (delays first when a name
    is both); ``FROM``/``TO`` numbers or percent of the file's value (``tau22:80%:120%:21``).

    Raises
    ------
    InputError
        One line starting with ``what``, naming the term: an unknown name, a bad number, an
        empty range, ``N`` outside ``2..MAX_AXIS_POINTS``, a delay range reaching 0.

    Examples
    --------
    >>> a = parse_axis("tau:50%:150%:5", "tests/data/chugging.yaml")
    >>> a.kind, np.round(a.values * 1e3, 9).tolist()          # ms
    ('delays', [1.5, 2.25, 3.0, 3.75, 4.5])
    """
    parts = str(text).split(":")
    if len(parts) not in (3, 4) or not parts[0].strip():
        raise InputError(f"{what}: expected NAME:FROM:TO[:N], got {show_value(text)}")
    name = parts[0].strip()
    engine = load_engine(engine_file)
    if name in engine.delays:
        kind, nominal = "delays", engine.delays[name]
    else:
        is_yaml = Path(engine_file).suffix.lower() not in (".npz", ".mat")
        params = parameter_values(read_text(engine_file), str(engine_file)) if is_yaml else {}
        if name not in params:
            raise InputError(f"{what}: no parameter or delay '{name}' in {engine_file} "
                             f"(delays: {', '.join(engine.delays) or 'none'}; parameters: "
                             f"{', '.join(params) or 'none'})")
        kind, nominal = "parameters", float(params[name])
    lo = _value(parts[1], nominal, what, "FROM")
    hi = _value(parts[2], nominal, what, "TO")
    n = DEFAULT_POINTS
    if len(parts) == 4:
        try:
            n = int(parts[3])
        except ValueError:
            raise InputError(f"{what}: N must be an integer, got {show_value(parts[3])}") \
                from None
        if not 2 <= n <= MAX_AXIS_POINTS:
            raise InputError(f"{what}: N must be 2..{MAX_AXIS_POINTS} grid points, got {n}")
    if not hi > lo:
        raise InputError(f"{what}: TO must be above FROM, got {lo:g}..{hi:g}")
    if kind == "delays" and lo <= 0:
        raise InputError(f"{what}: delay '{name}' must stay > 0 s, FROM is {lo:g}")
    return MapAxis(name, kind, float(lo), float(hi), n, nominal)


@dataclass(frozen=True, eq=False)
class Plane:
    """An engine file and two axes; :meth:`engine` builds the model at any ``(x, y)`` (the
    sweep's :class:`~.sweep.Variant`: parameters re-evaluated, delays replaced).  Small and
    picklable (engines are built where they are used, a few cached)."""

    file: str
    x: MapAxis
    y: MapAxis
    text: str | None = None
    state: dict | None = None
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def of(cls, engine_file: str | Path, x: MapAxis, y: MapAxis) -> "Plane":
        if x.name == y.name:
            raise InputError(f"map: the two axes vary the same quantity '{x.name}'")
        f = str(engine_file)
        if Path(f).suffix.lower() in (".npz", ".mat"):
            return cls(f, x, y, state=engine_state(load_engine(f)))
        return cls(f, x, y, text=read_text(f))

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k != "_cache"}

    def __setstate__(self, state):
        self.__dict__.update(state, _cache={})

    def engine(self, x: float, y: float) -> Engine:
        """The model at ``(x, y)``: the parameters' engine (parsed once per pair of parameter
        values, cached), then the delays replaced (cheap)."""
        over = {"parameters": {}, "delays": {}}
        over[self.x.kind][self.x.name] = float(x)
        over[self.y.kind][self.y.name] = float(y)
        key = tuple(sorted(over["parameters"].items()))
        eng = self._cache.get(key)
        if eng is None:
            eng = Variant(name=",".join(f"{k}={v:.6g}" for k, v in key) or "nominal",
                          text=self.text, file=self.file, state=self.state,
                          parameters=over["parameters"]).engine()
            if len(self._cache) > 4096:
                self._cache.clear()
            self._cache[key] = eng
        return eng.with_delays(**over["delays"]) if over["delays"] else eng

    def nominal(self) -> Engine:
        return load_engine(self.file)

    def scaled(self, u) -> tuple[float, float]:
        """``(x, y)`` of the unit-square coordinates ``u = (xn, yn)``."""
        return (self.x.lo + float(u[0]) * self.x.span, self.y.lo + float(u[1]) * self.y.span)


# --- results -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class BoundaryCurve:
    """One stability-boundary curve: points ``(x, y)`` in order and the crossing frequency
    ``f_hz`` there (0 on a real-root curve ``det M(0) = 0``)."""

    x: np.ndarray
    y: np.ndarray
    f_hz: np.ndarray
    kind: str                   # "crossing" (a pair at +-j omega) | "real" (a root at s = 0)
    closed: bool = False
    ends: tuple[str, ...] = ()

    def __post_init__(self):
        for k in ("x", "y", "f_hz"):
            object.__setattr__(self, k, frozen(np.asarray(getattr(self, k), float)))

    def to_dict(self) -> dict:
        return {"kind": self.kind, "closed": self.closed, "ends": list(self.ends),
                "x": self.x.tolist(), "y": self.y.tolist(), "f_hz": self.f_hz.tolist()}


@dataclass(frozen=True)
class Displacement:
    """How far an approximated boundary lies from the exact one (module docstring, step 4):
    ``distance`` in the max-norm of the unit square (None: one of the two has no boundary in
    the plane and the other has), ``x_fraction``/``y_fraction`` its components at the worst
    pair, ``at`` the exact-boundary side's point there ``(x, y)``."""

    distance: float | None
    x_fraction: float | None
    y_fraction: float | None
    at: tuple[float, float] | None = None

    def within(self, tol: float) -> bool:
        return self.distance is not None and self.distance <= tol

    def to_dict(self) -> dict:
        return {"distance": self.distance, "x_fraction": self.x_fraction,
                "y_fraction": self.y_fraction, "at": None if self.at is None else list(self.at)}


@dataclass(frozen=True)
class ModelMap:
    """One model on the plane: its verdicts and abscissae on the grid (shape ``(n_y, n_x)``),
    its boundary curves; for an approximated model also the displacement and the grid points
    ``(i_x, i_y)`` where its verdict is not the exact one.

    ``verdicts``: 1 STABLE, 0 UNSTABLE, -1 NOT DECIDED; ``abscissa``: the rightmost root's real
    part (1/s; NaN where none was found); ``certified``: the exact count settled there.
    """

    label: str
    selection: Mapping[str, str] | None
    verdicts: np.ndarray
    abscissa: np.ndarray
    certified: np.ndarray
    curves: tuple[BoundaryCurve, ...]
    unresolved: int = 0
    added_states: int | None = None
    displacement: Displacement | None = None
    disagreements: tuple[tuple[int, int], ...] = ()
    notes: tuple[str, ...] = ()
    #: wall times (s) of the grid (on the workers) and of the boundary curves (here)
    grid_s: float = field(default=0.0, compare=False)
    boundary_s: float = field(default=0.0, compare=False)

    def __post_init__(self):
        for k, dtype in (("verdicts", int), ("abscissa", float), ("certified", bool)):
            object.__setattr__(self, k, frozen(getattr(self, k), dtype))

    def to_dict(self) -> dict:
        word = {STABLE: "stable", UNSTABLE: "unstable", NOT_DECIDED: "not decided"}
        out = {"label": self.label,
               "selection": None if self.selection is None else dict(self.selection),
               "added_states": self.added_states,
               "verdicts": [[word[int(v)] for v in row] for row in self.verdicts],
               "abscissa": [[None if not np.isfinite(a) else float(a) for a in row]
                            for row in self.abscissa],
               "certified": self.certified.tolist(),
               "curves": [c.to_dict() for c in self.curves], "unresolved_seeds": self.unresolved,
               "notes": list(self.notes)}
        if self.selection is not None:
            out["displacement"] = None if self.displacement is None else \
                self.displacement.to_dict()
            out["disagreements"] = [list(p) for p in self.disagreements]
        return out


@dataclass(frozen=True)
class StabilityMap:
    """The exact map and the approximated ones of a plane (module docstring)."""

    engine: str
    x: MapAxis
    y: MapAxis
    fmax: float
    exact: ModelMap
    approximated: tuple[ModelMap, ...]
    map_tol: float | None = None
    exact_grid_s: float = 0.0
    jobs: int = 1
    backend: str = "loky"

    def model(self, label: str) -> ModelMap:
        return next(m for m in self.approximated if m.label == label)

    def to_dict(self) -> dict:
        """The JSON block ``map`` (docs/json.md)."""
        return {"format": MAP_FORMAT, "engine": self.engine, "fmax_hz": self.fmax,
                "x": self.x.to_dict(), "y": self.y.to_dict(), "map_tol": self.map_tol,
                "exact": self.exact.to_dict(),
                "approximated": [m.to_dict() for m in self.approximated],
                "exact_grid_s": self.exact_grid_s, "jobs": self.jobs, "backend": self.backend}


# --- the determinant on the plane --------------------------------------------------------------
def _scaled_det(eng: Engine, s: complex, f: np.ndarray) -> complex:
    """``det M(s) / prod_i |A_i|`` with ``A = |s| |D| + |B| + |C| diag(|f|) S`` (entrywise
    moduli: ``|det M| <= prod_i |A_i|`` by Hadamard's inequality), a scale-free zero function
    whose scale does not depend on the phases (so it is not constant where ``M`` is 1 x 1)."""
    M = characteristic_matrix(eng, [s], f)[0]
    A = linalg.characteristic_matrix(np.abs(s), np.abs(eng.D), np.abs(eng.B), np.abs(eng.C),
                                     eng.S, np.abs(f).T)[0].real
    norms = np.linalg.norm(A, axis=1)
    return complex(np.linalg.det(M / np.where(norms > 0, norms, 1.0)[:, None]))


class _Det:
    """``F(u)`` of the continuation: the normalized ``det M(j omega; x, y)`` of one model
    (exact: ``selection`` None), ``u = (omega / omega_scale, xn, yn)``; or with ``real`` the
    real ``det M(0; x, y)`` of ``u = (xn, yn)``."""

    def __init__(self, plane: Plane, selection, omega_scale: float, real: bool = False):
        self.plane, self.selection, self.w0, self.real = plane, selection, omega_scale, real

    def value(self, s: complex, x: float, y: float) -> complex:
        eng = self.plane.engine(x, y)
        f = link_factors(eng, [s], self.selection) if self.selection is not None else \
            np.exp(-s * eng.link_tau)[:, None]
        return _scaled_det(eng, s, f)

    def __call__(self, u) -> np.ndarray:
        if self.real:
            x, y = self.plane.scaled(u)
            return np.array([self.value(0j, x, y).real])
        x, y = self.plane.scaled(u[1:])
        d = self.value(1j * float(u[0]) * self.w0, x, y)
        return np.array([d.real, d.imag])


# --- the exact grid (on the workers) ----------------------------------------------------------
def _exact_points(plane: Plane, points, fmax: float) -> list:
    """``(verdict, abscissa, certified, seeds)`` of the exact model at grid points ``(i, j)``:
    ``seeds`` the roots nearest the axis on the right (unstable) or the rightmost (stable)."""
    xs, ys = plane.x.values, plane.y.values
    out = []
    for i, j in points:
        eng = plane.engine(xs[i], ys[j])
        try:
            rs = exact_roots(eng, fmax)
        except NumericalError as exc:
            out.append((NOT_DECIDED, math.nan, False, np.zeros(0, complex), str(exc)))
            continue
        st = rs.stability
        lam = np.r_[rs.roots, st.rhp_roots] if st is not None else rs.roots
        a = float(lam.real.max()) if lam.size else math.nan
        code = NOT_DECIDED if st is None or st.stable is None else STABLE if st.stable \
            else UNSTABLE
        if code == UNSTABLE:
            right = st.rhp_roots if st.rhp_roots.size else lam[lam.real > 0]
            seeds = right[np.argsort(right.real)]
        else:
            seeds = lam[np.argsort(-lam.real)][:2]
        out.append((code, a, bool(code != NOT_DECIDED and rs.count_matches), seeds,
                    "" if st is None else "; ".join(st.notes)))
    return out


def _approximated_points(plane: Plane, points, selection) -> list:
    xs, ys = plane.x.values, plane.y.values
    out = []
    for i, j in points:
        lam = approximated_eigenvalues(plane.engine(xs[i], ys[j]), selection)
        v = approximated_stability(lam)
        code = NOT_DECIDED if v is None else STABLE if v else UNSTABLE
        a = float(lam.real.max()) if lam.size else math.nan
        if code == STABLE:
            seeds = lam[np.argsort(-lam.real)][:2]
        else:
            right = lam[(lam.real >= 0) & (lam.imag >= 0)]
            seeds = right[np.argsort(right.real)]
        out.append((code, a, code != NOT_DECIDED, np.where(seeds.imag < 0, seeds.conj(), seeds),
                    ""))
    return out


def _on_grid(plane: Plane, fn, pool) -> list:
    """``fn(plane, points)`` over the grid in chunks (rows of ``x``), on ``pool`` if given;
    the results as a list over ``(i, j)`` in C order of ``(n_x, n_y)``."""
    pts = [(i, j) for i in range(plane.x.n) for j in range(plane.y.n)]
    n_chunks = max(1, min(len(pts), 4 * getattr(pool, "n_jobs", 1)))
    bounds = np.linspace(0, len(pts), n_chunks + 1).astype(int)
    chunks = [pts[a:b] for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    task = functools.partial(fn, plane)
    parts = pool.map(task, chunks) if pool is not None else [task(c) for c in chunks]
    return [r for part in parts for r in part]


def _grids(plane: Plane, results):
    nx, ny = plane.x.n, plane.y.n
    v = np.empty((ny, nx), int)
    a = np.empty((ny, nx))
    c = np.empty((ny, nx), bool)
    seeds = {}
    notes = []
    for (i, j), (code, ab, cert, sd, note) in zip(
            [(i, j) for i in range(nx) for j in range(ny)], results):
        v[j, i], a[j, i], c[j, i] = code, ab, cert
        seeds[(i, j)] = sd
        if note and code == NOT_DECIDED:
            notes.append(f"({plane.x.name}={plane.x.values[i]:.4g}, "
                         f"{plane.y.name}={plane.y.values[j]:.4g}): {note}")
    return v, a, c, seeds, notes


# --- the boundary ------------------------------------------------------------------------------
def _edges(verdicts):
    """Grid edges ``((i, j), (i2, j2))`` whose ends are STABLE and UNSTABLE (stable end first)."""
    ny, nx = verdicts.shape
    out = []
    for j in range(ny):
        for i in range(nx):
            for i2, j2 in ((i + 1, j), (i, j + 1)):
                if i2 >= nx or j2 >= ny:
                    continue
                a, b = verdicts[j, i], verdicts[j2, i2]
                if {int(a), int(b)} == {STABLE, UNSTABLE}:
                    out.append(((i, j), (i2, j2)) if a == STABLE else ((i2, j2), (i, j)))
    return out


def _near(curves_u, u, tol: float) -> bool:
    for P in curves_u:
        if P.shape[1] != u.size:
            continue
        if P.shape[0] == 1:
            d = np.max(np.abs(P[0] - u))
        else:
            a, b = P[:-1], P[1:]
            ab = b - a
            t = np.clip(np.einsum("ij,ij->i", u - a, ab) / np.maximum(
                np.einsum("ij,ij->i", ab, ab), 1e-30), 0, 1)
            d = np.min(np.max(np.abs(a + t[:, None] * ab - u), axis=1))
        if d < tol:
            return True
    return False


def _boundary(plane: Plane, selection, verdicts, abscissa, seeds, fmax: float):
    """The boundary curves of one model from its grid's sign changes (module docstring)."""
    w0 = 2 * np.pi * fmax
    nx, ny = plane.x.n, plane.y.n
    unit = lambda i, j: np.array([i / (nx - 1), j / (ny - 1)])
    F = _Det(plane, selection, w0)
    F0 = _Det(plane, selection, w0, real=True)
    traced: list[np.ndarray] = []
    curves: list[BoundaryCurve] = []
    unresolved = 0
    cell = 1.0 / max(nx - 1, ny - 1)
    for (i, j), (i2, j2) in _edges(verdicts):
        a, b = unit(i, j), unit(i2, j2)
        aa, ab = abscissa[j, i], abscissa[j2, i2]
        t0 = aa / (aa - ab) if np.isfinite(aa) and np.isfinite(ab) and aa < 0 < ab else 0.5
        t0 = float(np.clip(t0, 0.05, 0.95))
        guesses = [z for z in list(seeds[(i2, j2)]) + list(seeds[(i, j)])]
        found = None
        for z in guesses[:4]:
            if abs(z.imag) <= 1e-6 * max(1.0, abs(z)):          # a real root: s = 0
                G = lambda v: F0(a + float(v[0]) * (b - a))
                v, ok, _ = continuation.newton(G, [t0], max_step=1.0)
                if ok and -1e-6 <= v[0] <= 1 + 1e-6:
                    found = ("real", a + float(v[0]) * (b - a))
                    break
                continue
            G = lambda v: F(np.r_[v[0], a + v[1] * (b - a)])
            v, ok, _ = continuation.newton(G, [abs(z.imag) / w0, t0],
                                           max_step=max(1.0, abs(z.imag) / w0))
            if ok and -1e-6 <= v[1] <= 1 + 1e-6 and v[0] > 0:
                found = ("crossing", np.r_[v[0], a + v[1] * (b - a)])
                break
        if found is None:
            unresolved += 1
            continue
        kind, u0 = found
        if _near(traced, u0, 0.25 * cell):
            continue
        if kind == "real":
            tr = continuation.trace(F0, u0, [0.0, 0.0], [1.0, 1.0], h_max=min(0.03, cell))
            pts = tr.points
            xy = np.array([plane.scaled(p) for p in pts])
            f = np.zeros(len(pts))
        else:
            tr = continuation.trace(F, u0, [1e-9, 0.0, 0.0], [1e3, 1.0, 1.0],
                                    h_max=min(0.03, cell))
            pts = tr.points
            xy = np.array([plane.scaled(p[1:]) for p in pts])
            f = pts[:, 0] * w0 / (2 * np.pi)
        traced.append(pts)
        curves.append(BoundaryCurve(xy[:, 0], xy[:, 1], f, kind, tr.closed, tr.ends))
    return tuple(curves), unresolved


# --- displacement and disagreements ------------------------------------------------------------
def _dense(plane: Plane, curves) -> np.ndarray:
    """The curves' points in the unit square, segments split to :data:`_DENSE` or less."""
    out = []
    for c in curves:
        P = np.c_[(c.x - plane.x.lo) / plane.x.span, (c.y - plane.y.lo) / plane.y.span]
        if len(P) == 1:
            out.append(P)
            continue
        seg = np.max(np.abs(np.diff(P, axis=0)), axis=1)
        for k in range(len(P) - 1):
            m = max(1, int(math.ceil(seg[k] / _DENSE)))
            t = np.arange(m)[:, None] / m
            out.append(P[k] + t * (P[k + 1] - P[k]))
        out.append(P[-1:])
    return np.concatenate(out) if out else np.zeros((0, 2))


def _directed(A, B):
    """For each point of ``A`` the max-norm distance to the nearest of ``B``; the worst one's
    index in ``A``, its partner in ``B`` and the distance."""
    best_d, best = -1.0, (0, 0)
    for s in range(0, len(A), 512):
        D = np.max(np.abs(A[s:s + 512, None, :] - B[None, :, :]), axis=2)
        k = np.argmin(D, axis=1)
        d = D[np.arange(len(k)), k]
        w = int(np.argmax(d))
        if d[w] > best_d:
            best_d, best = float(d[w]), (s + w, int(k[w]))
    return best_d, best


def displacement(plane: Plane, exact, approximated) -> Displacement:
    """The displacement of the ``approximated`` curves from the ``exact`` ones (module
    docstring, step 4).

    Examples
    --------
    >>> ax = MapAxis("a", "parameters", 0.0, 2.0, 3, 1.0)
    >>> P = Plane("-", ax, replace(ax, name="b"))
    >>> line = lambda y: BoundaryCurve([0.0, 2.0], [y, y], [1.0, 1.0], "crossing")
    >>> d = displacement(P, [line(1.0)], [line(1.1)])
    >>> round(d.distance, 9), round(d.x_fraction, 9), round(d.y_fraction, 9)
    (0.05, 0.0, 0.05)
    """
    A, B = _dense(plane, exact), _dense(plane, approximated)
    if not len(A) and not len(B):
        return Displacement(0.0, 0.0, 0.0)
    if not len(A) or not len(B):
        return Displacement(None, None, None)
    d1, (ia, ib) = _directed(A, B)
    d2, (jb, ja) = _directed(B, A)
    pa, pb = (A[ia], B[ib]) if d1 >= d2 else (A[ja], B[jb])
    dx, dy = abs(pa[0] - pb[0]), abs(pa[1] - pb[1])
    at = plane.scaled(pa)
    return Displacement(float(max(d1, d2)), float(dx), float(dy), (float(at[0]), float(at[1])))


def _disagreements(exact: ModelMap, verdicts) -> tuple[tuple[int, int], ...]:
    ev = exact.verdicts
    bad = (ev != NOT_DECIDED) & (verdicts != ev)
    return tuple((int(i), int(j)) for j, i in zip(*np.nonzero(bad)))


# --- the maps ----------------------------------------------------------------------------------
def exact_map(plane: Plane, fmax: float, pool=None) -> ModelMap:
    """The exact model's grid (on ``pool``: a :class:`~selector.executor.JoblibPool` or
    :class:`~selector.executor.DaskPool`) and boundary curves."""
    t0 = time.perf_counter()
    v, a, c, seeds, notes = _grids(plane, _on_grid(
        plane, functools.partial(_exact_points_of, fmax=fmax), pool))
    t1 = time.perf_counter()
    curves, unresolved = _boundary(plane, None, v, a, seeds, fmax)
    return ModelMap("exact", None, v, a, c, curves, unresolved, notes=tuple(notes[:20]),
                    grid_s=t1 - t0, boundary_s=time.perf_counter() - t1)


def _exact_points_of(plane, points, fmax):
    return _exact_points(plane, points, fmax)


def _approximated_points_of(plane, points, selection):
    return _approximated_points(plane, points, selection)


def approximated_map(plane: Plane, fmax: float, exact: ModelMap, label: str,
                     selection: Mapping, *, added_states: int | None = None,
                     pool=None) -> ModelMap:
    """An approximated model's grid and boundary, its displacement from ``exact`` and the grid
    points where the verdicts differ."""
    grid = _grids(plane, _on_grid(
        plane, functools.partial(_approximated_points_of, selection=selection), pool))
    return _with_boundary(plane, fmax, exact, label, selection, grid, added_states)


def _with_boundary(plane, fmax, exact, label, selection, grid, added_states=None) -> ModelMap:
    v, a, c, seeds, _ = grid
    curves, unresolved = _boundary(plane, selection, v, a, seeds, fmax)
    names = {k if isinstance(k, str) else f"{k.delay}[{k.variable}]":     # a Link: its label
             getattr(s, "name", s) for k, s in selection.items()}
    return ModelMap(label, names, v, a, c, curves, unresolved, added_states,
                    displacement(plane, exact.curves, curves), _disagreements(exact, v))


# --- the selection criterion -------------------------------------------------------------------
@dataclass(frozen=True)
class MapVerdict:
    """The map criterion's verdict on one set (truthy when it passes), the protocol of the
    further criteria (``ok``, ``message``, ``to_dict``)."""

    ok: bool
    distance: float | None
    disagreements: int
    message: str

    def __bool__(self) -> bool:
        return self.ok

    def to_dict(self) -> dict:
        return {"ok": self.ok, "distance": self.distance, "disagreements": self.disagreements,
                "message": self.message}


class MapCriterion:
    """``check(selection_map) -> MapVerdict``: the set's boundary within ``tol`` of each axis's
    range of the exact one, and its verdict the exact one at every grid point (module
    docstring).  The exact map is computed once (given)."""

    def __init__(self, plane: Plane, fmax: float, exact: ModelMap, tol: float, pool=None):
        if not (math.isfinite(tol) and 0 < tol < 1):
            raise InputError(f"map tolerance must be a fraction in (0, 1), got {tol!r}")
        self.plane, self.fmax, self.exact, self.tol, self.pool = plane, fmax, exact, tol, pool

    def __call__(self, selection_map: Mapping) -> MapVerdict:
        grid = _grids(self.plane, _on_grid(self.plane, functools.partial(
            _approximated_points_of, selection=selection_map), self.pool))
        k = len(_disagreements(self.exact, grid[0]))
        n = self.plane.x.n * self.plane.y.n
        tol = f"tolerance {100 * self.tol:.2f} % of each axis's range"
        if k:                           # the verdicts first: no boundary traced for them
            d, ok = None, False
            msg = (f"stability map fails: {k} of {n} grid points with another verdict than "
                   f"the exact model's (the boundary is not traced then; {tol})")
        else:
            m = _with_boundary(self.plane, self.fmax, self.exact, "candidate", selection_map,
                               grid)
            d = m.displacement.distance
            ok = m.displacement.within(self.tol)
            where = "a boundary in the plane where the exact model has none, or none where " \
                "it has one" if d is None else f"the boundary displaced by {100 * d:.2f} %"
            msg = (f"stability map {'met' if ok else 'fails'}: the verdict of every one of the "
                   f"{n} grid points kept, {where} ({tol})")
        return MapVerdict(bool(ok), d, k, msg)


# --- the whole study ---------------------------------------------------------------------------
#: The comparison sets drawn on a map (labels of :func:`selector.selection.comparisons.compare`)
#: and how the map names them.
COMPARED = {"all none": "delays dropped", "all P1,1": "all P1,1", "preliminary": "preliminary"}


def _pool(jobs: int, backend: str, scheduler: str | None, stack):
    if backend == "dask":
        client = stack.enter_context(dask_client(scheduler))
        return stack.enter_context(DaskPool(client, "the stability map's grid"))
    if scheduler:
        raise InputError("a scheduler address needs the dask backend")
    return stack.enter_context(JoblibPool(jobs, backend))


def sweep_plane(sweep) -> Plane:
    """The plane of a sweep file's ``map:`` block (:class:`~.sweep.Sweep` ``.map``) on its
    engine file; an :class:`InputError` naming the file and the key."""
    if not sweep.map:
        raise InputError(f"{sweep.file}: no 'map:' block (map: {{x: NAME:FROM:TO[:N], "
                         "y: NAME:FROM:TO[:N]}})")
    axes = [parse_axis(sweep.map[k], sweep.engine_file, what=f"{sweep.file}: key 'map.{k}'")
            for k in ("x", "y")]
    return Plane.of(sweep.engine_file, *axes)


def _robust_map(plane, fmax, exact, sweep, batch_settings, map_tol, jobs, backend, scheduler,
                pool, progress):
    """The sweep's robust set (:func:`.runner.run_batch`, the map criterion among the robust
    search's with ``map_tol``) and its map."""
    criterion = None if map_tol is None else MapCriterion(plane, fmax, exact, map_tol, pool)
    res = run_batch(sweep.variants, batch_settings, jobs=jobs, backend=backend,
                    scheduler=scheduler, sweep=sweep.file, progress=progress,
                    criterion=criterion)
    r = res.robust
    smap = {c.delay: c.function if c.function is not None else c.approximant
            for c in r.choices}
    return res, approximated_map(plane, fmax, exact, "robust", smap,
                                 added_states=r.added_states, pool=pool)


def run_map(plane: Plane, spec: ScoringSpec, *, map_tol: float | None = None,
            algorithm="auto", limits: Limits = Limits(),
            comparisons: Comparisons = Comparisons(), jobs: int = 1, backend: str = "loky",
            scheduler: str | None = None, progress=None, exact: ModelMap | None = None,
            sweep=None, batch_settings=None):
    """The exact map on the workers, the selection on the nominal engine (with ``map_tol``:
    the map criterion among its criteria, :class:`MapCriterion`), then the maps of the selected
    set and of the comparison sets (delays dropped, all P1,1, the preliminary choice); with a
    ``sweep`` (:class:`~.sweep.Sweep`) also the robust set over its variants
    (:func:`.runner.run_batch` with ``batch_settings``; with ``map_tol`` the map criterion is
    asked of the robust search's sets too) and its map, ``"robust"``.

    ``exact``: the plane's exact map computed already (:func:`exact_map` at ``spec.fmax``),
    reused.

    Returns
    -------
    (StabilityMap, Selection, BatchResult or None)
    """
    if backend not in ("loky", "threading", "dask"):
        raise InputError(f"backend must be one of loky, threading, dask, got "
                         f"{show_value(backend)}")
    progress = as_progress(progress)
    engine = plane.nominal()
    with ExitStack() as stack:
        pool = _pool(jobs, backend, scheduler, stack)
        t0 = time.perf_counter()
        if exact is None:
            with progress.task("exact map"):
                exact = exact_map(plane, spec.fmax, pool)
        grid_s = time.perf_counter() - t0
        criteria = ()
        if map_tol is not None:
            criteria = (("map", MapCriterion(plane, spec.fmax, exact, map_tol, pool)),)
        sel = select(engine, spec, algorithm, limits=limits, comparisons=comparisons,
                     progress=progress, criteria=criteria)
        sets = [("selected", sel.selection_map, sel.added_states)]
        for c in sel.comparisons:
            label = next((v for k, v in COMPARED.items() if c.label.startswith(k)), None)
            if label is not None:
                sets.append((label, dict(c.selection), c.added_states))
        with progress.task("approximated maps", total=len(sets), unit="sets") as bar:
            maps = []
            for label, smap, states in sets:
                maps.append(approximated_map(plane, spec.fmax, exact, label, smap,
                                             added_states=states, pool=pool))
                bar.update()
        batch = None
        if sweep is not None:
            batch, robust = _robust_map(plane, spec.fmax, exact, sweep, batch_settings, map_tol,
                                        jobs, backend, scheduler, pool, progress)
            maps.insert(1, robust)
    n_jobs = getattr(pool, "n_jobs", 1)
    return StabilityMap(engine.name, plane.x, plane.y, spec.fmax, exact, tuple(maps), map_tol,
                        grid_s, n_jobs, backend), sel, batch
