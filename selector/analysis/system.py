"""The approximated engine as a finite-dimensional system (paper eqs. 10-11 inserted in eq. 4).

Every delay link ``y_l = x_j(l)(t - tau_l)`` is replaced by a realization ``(Ar, Br, Cr, Dr)`` of
its approximant ``F_l(s tau_l)`` with input ``x_j`` and output ``y_l``:

    z_l' = Ar z_l + Br x_j,        y_l = Cr z_l + Dr x_j.

With the model ``D x' + B x + sum_l c_l y_l = E u`` this gives the descriptor system

    [D 0] [x]'   [-B - sum_l c_l Dr_l e_j^T   -c_l Cr_l] [x]   [E]
    [0 I] [z]  = [Br_l e_j^T                   Ar_l    ] [z] + [0] u,     y = C_out [x; z],

named states ``x`` (the engine variables) and ``<delay>:<variable>:z<i>`` (link states).  A
``"none"`` link is ``F = 1``: no states, ``Dr = 1``.  When the algebraic part is regular (index
one) :meth:`DescriptorSystem.to_ode` eliminates the algebraic variables.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ..arrays import frozen
from ..errors import InputError, NumericalError
from ..files import atomic_output
from ..linalg import RCOND_MIN, equilibrated_rcond
from ..model import Engine
from ..model.matrices import decode_strings
from .frequency import resolve_links

__all__ = ["DescriptorSystem", "ExplicitSystem", "assemble", "load_system", "output_variables"]


@dataclass(frozen=True, eq=False, kw_only=True)
class _System:
    """The matrices and names both kinds of system share (keyword-only fields)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]

    def __post_init__(self):
        # read-only matrices, tuple names, and shapes that agree with the names (E, A: states x
        # states, B: states x inputs, C: outputs x states, D: outputs x inputs)
        arrays = ("E", "A", "B", "C", "D") if hasattr(self, "E") else ("A", "B", "C", "D")
        for k in arrays:
            object.__setattr__(self, k, frozen(getattr(self, k)))
        for k in ("state_names", "input_names", "output_names"):
            object.__setattr__(self, k, tuple(str(x) for x in getattr(self, k)))
        n, nu, ny = len(self.state_names), len(self.input_names), len(self.output_names)
        shapes = {"E": (n, n), "A": (n, n), "B": (n, nu), "C": (ny, n), "D": (ny, nu)}
        for k in arrays:
            if getattr(self, k).shape != shapes[k]:
                raise ValueError(f"{type(self).__name__}.{k} has shape {getattr(self, k).shape}, "
                                 f"expected {shapes[k]}")


@dataclass(frozen=True, eq=False, kw_only=True)
class ExplicitSystem(_System):
    """An explicit state-space model ``x' = A x + B u, y = C x + D u``.

    Unpacks as ``A, B, C, D = system``.  ``state_names`` are engine variables and link states
    when the differential variables could be kept as states, else ``xi1, xi2, ...`` (the
    combinations ``E1 x`` of the differentiated variables, see :meth:`DescriptorSystem.to_ode`).
    """

    name: str = ""

    def __iter__(self):
        return iter((self.A, self.B, self.C, self.D))

    def frequency_response(self, s) -> np.ndarray:
        """``C (sI - A)^-1 B + D``, shape ``(ns, ny, nu)``."""
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        n = self.A.shape[0]
        X = np.linalg.solve(s[:, None, None] * np.eye(n) - self.A, np.broadcast_to(
            self.B, (s.size,) + self.B.shape))
        return self.C @ X + self.D

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``A`` (rad/s)."""
        return np.linalg.eigvals(self.A)


@dataclass(frozen=True, eq=False, kw_only=True)
class DescriptorSystem(_System):
    """``E x' = A x + B u, y = C x + D u`` of an engine with its delays approximated.

    Attributes
    ----------
    E, A : ndarray, shape (n, n)
    B : ndarray, shape (n, K)
    C : ndarray, shape (ny, n)
    D : ndarray, shape (ny, K)
    state_names : tuple of str
        Engine variables first, then ``<delay>:<variable>:z<i>`` per link state.
    input_names, output_names : tuple of str
    engine : str
        Engine name.
    selection : mapping link label -> approximant name
        ``"<variable>(t - <delay>)" -> "P2,2"`` for every link.
    n_variables : int
        Number of engine variables (the first states).
    """

    E: np.ndarray
    engine: str = ""
    selection: Mapping[str, str] = field(default_factory=dict)
    n_variables: int = 0

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "selection", dict(self.selection))

    @property
    def n_states(self) -> int:
        return len(self.state_names)

    @property
    def order(self) -> int:
        """Number of link states added by the approximants."""
        return self.n_states - self.n_variables

    # --- frequency response -------------------------------------------------------------------
    def frequency_response(self, s) -> np.ndarray:
        """``C (sE - A)^-1 B + D`` for an array of complex ``s``; shape ``(ns, ny, K)``.

        Raises
        ------
        NumericalError
            ``sE - A`` singular at some ``s`` (an eigenvalue there).
        """
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        P = s[:, None, None] * self.E - self.A
        try:
            X = np.linalg.solve(P, np.broadcast_to(self.B, (s.size,) + self.B.shape))
        except np.linalg.LinAlgError:
            raise NumericalError(f"system '{self.engine}': sE - A is singular on the frequency "
                                 "grid (an eigenvalue on the imaginary axis)") from None
        return self.C @ X + self.D

    # --- explicit ODE -------------------------------------------------------------------------
    def to_ode(self, rcond_min: float = RCOND_MIN) -> ExplicitSystem:
        """Eliminate the algebraic variables: ``x' = A x + B u, y = C x + D u``.

        Let ``r = rank E``, ``W E = E1`` a basis of the row space of ``E`` and ``N`` a basis of
        its left null space.  With ``xi = E1 x`` the system reads ``xi' = W (A x + B u)`` and
        ``0 = N^T (A x + B u)``.  It is of index one iff ``K = [E1; N^T A]`` is invertible; then
        ``x = K^-1 [xi; -N^T B u]``.  When the nonzero columns of ``E`` number exactly ``r``,
        ``E1`` selects those variables and the states keep their names (the usual case: each
        derivative belongs to one variable); otherwise the states are ``xi1 ... xir``.

        Raises
        ------
        NumericalError
            ``K`` singular or ill-conditioned: the algebraic equations do not determine the
            algebraic variables (index > 1, or a purely algebraic loop through ``F = 1`` links).
        """
        E, A, B = self.E, self.A, self.B
        n = E.shape[0]
        U, sv, Vt = np.linalg.svd(E)
        tol = max(E.shape) * np.finfo(float).eps * (sv[0] if sv.size else 0.0)
        r = int(np.sum(sv > tol))
        cols = np.flatnonzero(np.any(E != 0, axis=0))
        if cols.size == r:
            E1 = np.zeros((r, n))
            E1[np.arange(r), cols] = 1.0
            names = tuple(self.state_names[j] for j in cols)
        else:
            E1 = Vt[:r]
            names = tuple(f"xi{i + 1}" for i in range(r))
        W = ((E1 @ Vt[:r].T) / sv[:r]) @ U[:, :r].T        # E1 pinv(E), so that W E = E1
        N = U[:, r:]
        K = np.vstack([E1, N.T @ A])
        rc = float(equilibrated_rcond(K))
        if rc < rcond_min:
            alg = n - r
            raise NumericalError(
                f"system '{self.engine}': the {alg} algebraic equations do not determine the "
                f"algebraic variables (index > 1 or an algebraic loop; reciprocal condition "
                f"{rc:.2g}); no explicit ODE, use the descriptor form")
        Kinv = np.linalg.inv(K)
        G, G2 = Kinv[:, :r], Kinv[:, r:]
        H = -G2 @ (N.T @ B)                     # x = G xi + H u
        return ExplicitSystem(A=W @ A @ G, B=W @ (A @ H + B), C=self.C @ G,
                              D=self.C @ H + self.D, state_names=names,
                              input_names=self.input_names, output_names=self.output_names,
                              name=self.engine)

    def to_control(self):
        """The explicit ODE as a :class:`control.StateSpace` with named signals."""
        import control
        ode = self.to_ode()
        return control.ss(ode.A, ode.B, ode.C, ode.D, states=list(ode.state_names),
                          inputs=list(self.input_names), outputs=list(self.output_names),
                          name=self.engine.replace(".", "_") or None)   # python-control: no dots

    # --- files --------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write to ``.npz`` or ``.mat``: ``E A B C D``, ``state_names``, ``input_names``,
        ``output_names``, ``engine``, ``selection`` (JSON) and ``n_variables``; read back by
        :func:`load_system`.  The user-facing export (``--export``: an explicit ``ss`` where the
        descriptor is regular, else ``dss``) is :func:`selector.output.export.export_system`."""
        path = Path(path)
        names = {k: list(getattr(self, k)) for k in ("state_names", "input_names",
                                                      "output_names")}
        data = {"E": self.E, "A": self.A, "B": self.B, "C": self.C, "D": self.D,
                "engine": self.engine, "selection": json.dumps(self.selection),
                "n_variables": np.array(self.n_variables)}
        if path.suffix.lower() not in (".npz", ".mat"):
            raise InputError(f"{path}: unknown system file type (use .npz or .mat)")
        write_arrays(path, data, names)
        return path


def write_arrays(path: Path, data: dict, names: dict) -> None:
    """Write ``data`` (arrays, strings) and the name lists ``names`` to ``.npz`` (names as
    string arrays) or ``.mat`` (names as column cell arrays of char, what MATLAB's ``ss`` takes),
    atomically; the one writer of the system files."""
    data = dict(data)
    if path.suffix.lower() == ".npz":
        data.update({k: np.array(list(v), dtype=str) for k, v in names.items()})
        with atomic_output(path, "wb") as fh:
            np.savez(fh, **data)
        return
    from scipy.io import savemat              # lazy: scipy.io only for MATLAB files
    for k, v in names.items():
        cell = np.empty((len(v), 1), dtype=object)
        for i, name in enumerate(v):
            cell[i, 0] = name
        data[k] = cell
    with atomic_output(path, "wb") as fh:
        savemat(fh, data, do_compression=True)


def load_system(path: str | Path) -> DescriptorSystem:
    """Read a system written by :meth:`DescriptorSystem.save`."""
    path = Path(path)
    if path.suffix.lower() == ".npz":
        with np.load(path, allow_pickle=False) as z:
            raw = {k: z[k] for k in z.files}
    else:
        from scipy.io import loadmat      # lazy: scipy.io only for MATLAB files
        raw = loadmat(str(path))
    names = {k: decode_strings(raw[k]) for k in ("state_names", "input_names", "output_names")}
    n, nu, ny = (len(names[k]) for k in ("state_names", "input_names", "output_names"))

    def mat(k, shape):
        a = np.asarray(raw[k], dtype=float)
        return a.reshape(shape) if a.size == 0 else a

    return DescriptorSystem(
        E=mat("E", (n, n)), A=mat("A", (n, n)), B=mat("B", (n, nu)), C=mat("C", (ny, n)),
        D=mat("D", (ny, nu)), engine=" ".join(decode_strings(raw["engine"])),
        selection=json.loads(" ".join(decode_strings(raw["selection"])) or "{}"),
        n_variables=int(np.asarray(raw["n_variables"]).ravel()[0]), **names)


def output_variables(engine: Engine, outputs=None) -> list[str]:
    """The output variables of an assembled system: ``None`` or ``"channels"`` the channels'
    outputs (every variable when there are none), ``"all"`` every variable, else the names
    given (a sequence, or one name).

    Raises
    ------
    InputError
        A name that is not a variable of the engine.
    """
    if outputs is None or (isinstance(outputs, str) and outputs == "channels"):
        outs = list(dict.fromkeys(ch.output for ch in engine.channels.values()))
        return outs or list(engine.variables)
    if isinstance(outputs, str):
        if outputs == "all":
            return list(engine.variables)
        outputs = [outputs]
    outs = list(outputs)
    for o in outs:
        if o not in engine.variables:
            raise InputError(f"engine '{engine.name}' has no variable '{o}' to output")
    return outs


def assemble(engine: Engine, selection: Mapping, outputs: Sequence[str] | str | None = None
             ) -> DescriptorSystem:
    """The descriptor system of ``engine`` with every delay link replaced by its approximant.

    Parameters
    ----------
    engine : Engine
    selection : mapping
        Delay name or :class:`~selector.model.Link` -> approximant name or object (see
        :func:`selector.analysis.frequency.resolve_links`).  Every link must be covered; ``"none"``
        drops the delay (``F = 1``).
    outputs : sequence of str, "all", "channels" or None
        Output variables (:func:`output_variables`); default (``"channels"``) the channels'
        outputs (all variables if there are none).

    Returns
    -------
    DescriptorSystem
        Its frequency response equals the rational-substitution gains of
        :func:`selector.analysis.frequency.response` with the same selection.

    Raises
    ------
    InputError
        A link without an approximant, or an unknown key or output.
    """
    approx = resolve_links(engine, selection)
    missing = sorted({l.delay for l, a in zip(engine.links, approx) if a is None})
    if missing:
        raise InputError(f"engine '{engine.name}': no approximant chosen for delay(s) "
                         f"{', '.join(missing)} (use \"none\" to drop a delay)")
    n, K = engine.n_variables, len(engine.inputs)
    jl = engine.link_variable_index
    taus = engine.link_tau
    blocks = []
    for l, a in enumerate(approx):
        Ar, Br, Cr, Dr = (np.atleast_2d(np.asarray(m, dtype=float)) for m in a.state_space(taus[l]))
        k = Ar.shape[0] if Ar.size else 0
        blocks.append((Ar.reshape(k, k), Br.reshape(k, 1), Cr.reshape(1, k), float(Dr.ravel()[0])))
    nz = sum(b[0].shape[0] for b in blocks)
    N = n + nz
    Ed = np.zeros((N, N))
    Ad = np.zeros((N, N))
    Ed[:n, :n] = engine.D
    Ed[n:, n:] = np.eye(nz)
    Ad[:n, :n] = -engine.B
    names = list(engine.variables)
    i = n
    for l, (Ar, Br, Cr, Dr) in enumerate(blocks):
        c, j, k = engine.C[:, l], jl[l], Ar.shape[0]
        Ad[:n, j] -= c * Dr                             # feed-through x_j -> y_l
        Ad[:n, i:i + k] -= np.outer(c, Cr[0])           # y_l = Cr z_l + ...
        Ad[i:i + k, j] += Br[:, 0]                      # z_l' = Ar z_l + Br x_j
        Ad[i:i + k, i:i + k] = Ar
        link = engine.links[l]
        names += [f"{link.delay}:{link.variable}:z{q + 1}" for q in range(k)]
        i += k
    Bd = np.zeros((N, K))
    Bd[:n] = engine.E
    outs = output_variables(engine, outputs)
    Cd = np.zeros((len(outs), N))
    Cd[np.arange(len(outs)), [engine.variables.index(o) for o in outs]] = 1.0
    labels = {f"{l.variable}(t - {l.delay})": getattr(a, "name", str(a))
              for l, a in zip(engine.links, approx)}
    return DescriptorSystem(E=Ed, A=Ad, B=Bd, C=Cd, D=np.zeros((len(outs), K)),
                            state_names=tuple(names), input_names=engine.inputs,
                            output_names=tuple(outs), engine=engine.name, selection=labels,
                            n_variables=n)
