"""Names of approximants, the cached constructor :func:`approximant` and :func:`candidates`.

Spelling (ARCHITECTURE.md, used on the command line and in every report):

==============  =========  =====================================================  ==========
name            family     function                                               order
==============  =========  =====================================================  ==========
``none``        none       ``1`` (delay dropped)                                  0
``T0,n``        T0         ``1/(1 + z + ... + z^n/n!)`` (eq. 13)                  n
``Tn,n``        Tn         Taylor of ``e^{-z/2}/e^{z/2}`` (eq. 14)                n
``Pm,n``        P          Pade ``[m/n]``, ``0 <= m <= n`` (eq. 15)               n
``Pi0,n``       Pi0        ``1/Paynter_n(z)`` (eqs. 12, 16)                       n
``Pin,n``       Pin        ``Paynter_n(-z/2)/Paynter_n(z/2)`` (eq. 17)            n
``Rk(T0,1)``    R(T0,1)    ``(1 + z/k)^-k`` (eq. 20)                              k
``Rk(T0,2)``    R(T0,2)    ``(1 + z/k + z^2/(2k^2))^-k`` (eq. 21)                 2k
``Rk(P1,1)``    R(P1,1)    ``((1 - z/2k)/(1 + z/2k))^k`` (eq. 22)                 k
``Bm,n@band``   B          band-optimal, :mod:`selector.approximants.band`             n
==============  =========  =====================================================  ==========

Identical functions share :attr:`Approximant.key`; :func:`candidates` keeps one of them under
its canonical name (the first family in :data:`families` order that contains it: ``T0,1`` for
``P0,1 = Pi0,1 = R1(T0,1)``, ``P1,1`` for ``T1,1 = Pi1,1 = R1(P1,1)``, ``T0,n`` for ``P0,n``,
``T0,2`` for ``R1(T0,2)``) and lists the others in :attr:`Approximant.aliases`.
"""

from __future__ import annotations

import copyreg
import re
from fractions import Fraction
from functools import lru_cache
from typing import Iterable

from ..arrays import frozen
from ..errors import InputError
from . import coefficients as cf
from .core import Approximant, function_key

#: Highest order the closed forms are offered for (coefficients stay exact; realizations are
#: checked to order 20).
MAX_ORDER = 40


class _Families(tuple):
    """Family spellings in canonical order; also callable (``families()``) for convenience."""

    def __call__(self) -> tuple[str, ...]:
        return tuple(self)


#: Family names accepted by ``candidates(families=...)`` and ``table --families``.
families = _Families(("none", "T0", "P", "Tn", "Pi0", "Pin", "R(T0,1)", "R(T0,2)", "R(P1,1)"))

SPELLINGS = ("none", "T0,n", "Tn,n", "Pm,n (0<=m<=n; Pn,n also pade(T, n) or pade:n)", "Pi0,n", "Pin,n", "Rk(T0,1)", "Rk(T0,2)",
             "Rk(P1,1)", "Bm,n@band")

_PAIR = re.compile(r"^(T|P|PI)(\d+),(\d+)$")
_CHAIN = re.compile(r"^R(\d+)\((T0,1|T0,2|P1,1)\)$")
_BAND = re.compile(r"^B(\d+),(\d+)(?:@(.+))?$")
#: MATLAB's and ControlSystems.jl's spelling of the Pade ``[n/n]``: ``pade(T, n)`` (the delay
#: ``T`` is the slot's, so any value is accepted and ignored), ``pade(n)``, and ``pade:n`` (the
#: ``reference`` setting's spelling).
_PADE = re.compile(r"^PADE(?::(\d+)|\((?:[^,()]*,)?(\d+)\))$")


def pade_alias(name: str) -> str | None:
    """The MATLAB/Julia spelling ``pade:n`` of a canonical ``Pn,n`` (None for any other name).

    Examples
    --------
    >>> pade_alias("P2,2"), pade_alias("P1,2"), parse("pade(tau22, 2)")[2], parse("pade:3")[2]
    ('pade:2', None, 'P2,2', 'P3,3')
    """
    m = _PAIR.match(name.upper())
    return f"pade:{m.group(3)}" if m and m.group(1) == "P" and m.group(2) == m.group(3) \
        else None


def _bad(name: str, why: str) -> InputError:
    return InputError(f"unknown approximant '{name}': {why}; valid spellings: "
                      + ", ".join(SPELLINGS))


def parse(name: str) -> tuple[str, tuple, str]:
    """``(family, params, canonical spelling)`` of an approximant name.

    ``params`` is ``()`` for none, ``(m, n)`` for T/P/Pi families, ``(k,)`` for chains,
    ``(m, n, band)`` for band-optimal (band may be None).  Case and blanks are ignored
    (``P 2,2``); ``Π`` is accepted for ``Pi``, MATLAB's and Julia's ``pade(T, n)`` (and
    ``pade:n``) for ``Pn,n``.
    """
    if not isinstance(name, str):
        raise _bad(str(name), "not a string")
    s = "".join(name.split()).upper().replace("Π", "PI").replace("П", "PI")
    if s == "NONE":
        return "none", (), "none"
    if mt := _PADE.match(s):                    # pade(T, n) / pade:n -> Pn,n
        n = mt.group(1) or mt.group(2)
        s = f"P{n},{n}"
    if mt := _PAIR.match(s):
        fam, m, n = mt.group(1), int(mt.group(2)), int(mt.group(3))
        if not 1 <= n <= MAX_ORDER:
            raise _bad(name, f"order n must be 1..{MAX_ORDER}")
        if fam == "P":
            if m > n:
                raise _bad(name, "Pade Pm,n needs 0 <= m <= n")
            return "P", (m, n), f"P{m},{n}"
        label = "T" if fam == "T" else "Pi"
        if m == 0:
            return label + "0", (0, n), f"{label}0,{n}"
        if m == n:
            return label + "n", (n, n), f"{label}{n},{n}"
        raise _bad(name, f"{label} approximants are {label}0,n or {label}n,n")
    if mt := _CHAIN.match(s):
        k, elem = int(mt.group(1)), mt.group(2)
        order = 2 * k if elem == "T0,2" else k
        if k < 1 or order > MAX_ORDER:
            raise _bad(name, f"chain length k must give order 1..{MAX_ORDER}")
        return f"R({elem})", (k,), f"R{k}({elem})"
    if mt := _BAND.match(s):
        m, n, band = int(mt.group(1)), int(mt.group(2)), mt.group(3)
        if not (0 <= m <= n and 1 <= n <= MAX_ORDER):
            raise _bad(name, "band-optimal Bm,n needs 0 <= m <= n, n >= 1")
        if band is not None:
            try:
                band = float(band)
            except ValueError:
                band = float("nan")
            if not (band > 0 and band < float("inf")):
                raise _bad(name, "band after '@' must be a positive number (omega*tau)max")
            # the fits' package loads only for a band-optimal name (a fast start, issue 22)
            from .band import band_label
            # the spelling of the fitted object's name (band rounded as it is fitted)
            return "B", (m, n, band), f"B{m},{n}@{band_label(band)}"
        return "B", (m, n, None), f"B{m},{n}"
    raise _bad(name, "not recognised")


_ELEMENT = {"T0,1": ([Fraction(1)], cf.taylor_exp(1)),
            "T0,2": ([Fraction(1)], cf.taylor_exp(2)),
            "P1,1": cf.pade(1, 1)}


def exact_coefficients(family: str, params: tuple):
    """Exact ascending ``(num, den)`` (lists of Fraction) and, for chains, the element."""
    if family == "none":
        return [Fraction(1)], [Fraction(1)], None
    if family == "T0":
        return [Fraction(1)], cf.taylor_exp(params[1]), None
    if family == "Tn":
        den = cf.scale(cf.taylor_exp(params[1]), Fraction(1, 2))
        return cf.reflect(den), den, None
    if family == "P":
        return (*cf.pade(*params), None)
    if family == "Pi0":
        return [Fraction(1)], cf.paynter_exp(params[1]), None
    if family == "Pin":
        den = cf.scale(cf.paynter_exp(params[1]), Fraction(1, 2))
        return cf.reflect(den), den, None
    elem = _ELEMENT[family[2:-1]]
    k = params[0]
    enum, eden = (cf.scale(p, Fraction(1, k)) for p in elem)
    return cf.polypow(enum, k), cf.polypow(eden, k), (enum, eden)


@lru_cache(maxsize=None)
def _float_coefficients(family: str, params: tuple):
    """:func:`exact_coefficients` rounded to floats (tuples): what an approximant is built from."""
    num, den, element = exact_coefficients(family, params)
    return _floats(num), _floats(den), None if element is None else tuple(map(_floats, element))


def _floats(p) -> tuple[float, ...]:
    return tuple(float(c) for c in p)


def alias_names(family: str, params: tuple) -> tuple[str, ...]:
    """All spellings of the same function, canonical first (closed-form identities)."""
    if family == "none":
        return ("none",)
    if family.startswith("R("):
        k, elem = params[0], family[2:-1]
        if k == 1:
            return alias_names(*parse(elem)[:2]) + (f"R1({elem})",)
        return (f"R{k}({elem})",)
    m, n = params[0], params[1]
    if (family in ("T0", "Pi0") and n == 1) or (family == "P" and (m, n) == (0, 1)):
        return ("T0,1", "P0,1", "Pi0,1", "R1(T0,1)")
    if (family in ("Tn", "Pin") and n == 1) or (family == "P" and (m, n) == (1, 1)):
        return ("P1,1", "T1,1", "Pi1,1", "R1(P1,1)")
    if family == "T0" or (family == "P" and m == 0):
        return (f"T0,{n}", f"P0,{n}") + (("R1(T0,2)",) if n == 2 else ())
    return (f"{dict(Tn='T', Pin='Pi', Pi0='Pi', P='P')[family]}{m},{n}",)


@lru_cache(maxsize=None)
def _build(family: str, params: tuple, name: str) -> Approximant:
    num, den, element = _float_coefficients(family, params)
    sections = None
    if element is not None:
        enum, eden = (frozen(p) for p in element)
        sections = ((enum, eden),) * params[0]
    return Approximant(name=name, family=family, order=len(den) - 1, m=len(num) - 1,
                       num=num, den=den, sections=sections,
                       aliases=alias_names(family, params))


def approximant(name: str | Approximant, band: float | None = None) -> Approximant:
    """The approximant called ``name`` (cached: the same object for the same spelling).

    Parameters
    ----------
    name : str
        ``none``, ``T0,n``, ``Tn,n``, ``Pm,n``, ``Pi0,n``, ``Pin,n``, ``Rk(T0,1)``, ``Rk(T0,2)``,
        ``Rk(P1,1)``, or ``Bm,n@band`` / ``Bm,n`` with ``band`` (band-optimal, fitted by
        :func:`selector.approximants.band.band_optimal` on ``0 <= omega tau <= band``).
    band : float, optional
        Band ``(omega tau)_max`` of a band-optimal approximant.

    Raises
    ------
    selector.errors.InputError
        For a name that is not one of the spellings above (the message lists them).
    """
    if isinstance(name, Approximant):
        return name
    if isinstance(name, str) and name.strip().lower().startswith("bw"):
        # engine-weighted fits: the name holds a hash of the weights, not the weights
        raise InputError(f"'{name.strip()}' is an engine-weighted band-optimal fit: it is "
                         "defined by its coefficients, not its name; take it from the lock "
                         "file or JSON result that records them")
    family, params, canon = parse(name)
    if family == "B":
        m, n, b = params
        b = band if band is not None else b
        if b is None:
            raise InputError(f"band-optimal approximant '{name}' needs a band: write "
                             f"'B{m},{n}@<omega*tau max>' or pass band=")
        from .band import band_optimal
        return band_optimal(m, n, float(b))
    return _build(family, params, canon)



def _pickled(a: Approximant):
    """How an :class:`Approximant` pickles (registered with :mod:`copyreg`): a library function
    by its name, arriving as the cached object (a batch's thousands of results, and its
    workers' messages, hold one object per function); fitted and custom ones by value."""
    if a.family not in ("B", "custom"):
        try:
            if approximant(a.name) is a:
                return approximant, (a.name,)
        except InputError:                      # a name of its own
            pass
    return a.__reduce_ex__(2)


copyreg.pickle(Approximant, _pickled)

def family_members(family: str, max_order: int) -> list[str]:
    """Names of one family with order <= max_order, by order."""
    if family == "none":
        return ["none"]
    if family == "T0":
        return [f"T0,{n}" for n in range(1, max_order + 1)]
    if family == "Tn":
        return [f"T{n},{n}" for n in range(1, max_order + 1)]
    if family == "P":
        return [f"P{m},{n}" for n in range(1, max_order + 1) for m in range(n + 1)]
    if family == "Pi0":
        return [f"Pi0,{n}" for n in range(1, max_order + 1)]
    if family == "Pin":
        return [f"Pi{n},{n}" for n in range(1, max_order + 1)]
    if family in ("R(T0,1)", "R(P1,1)"):
        return [f"R{k}{family[1:]}" for k in range(1, max_order + 1)]
    if family == "R(T0,2)":
        return [f"R{k}(T0,2)" for k in range(1, max_order // 2 + 1)]
    raise InputError(f"unknown approximant family '{family}'; valid families: " + ", ".join(families))


def _family_arg(fams) -> tuple[str, ...]:
    if fams is None:
        return tuple(families)
    if isinstance(fams, str):
        fams = [f for f in re.split(r"[\s;]+|,(?![^()]*\))", fams) if f]
    out = []
    lookup = {f.upper().replace(" ", ""): f for f in families}
    for f in fams:
        key = str(f).upper().replace(" ", "").replace("Π", "PI")
        if key not in lookup:
            raise InputError(f"unknown approximant family '{f}'; valid families: "
                             + ", ".join(families))
        out.append(lookup[key])
    return tuple(dict.fromkeys(out))


@lru_cache(maxsize=64)
def _candidates(max_order: int, fams: tuple[str, ...]) -> tuple[Approximant, ...]:
    seen: dict[tuple, Approximant] = {}
    rank = {f: i for i, f in enumerate(families)}
    for fam in sorted(fams, key=rank.get):
        for name in family_members(fam, max_order):
            family, params, canon = parse(name)
            # the key from the coefficients: an alias met again is not built
            key = function_key(*_float_coefficients(family, params)[:2])
            if key not in seen:
                seen[key] = _build(family, params, canon)
    # "none" first, then by order (stable: family order, then numerator degree)
    return tuple(sorted(seen.values(), key=lambda a: a.order))


def candidates(max_order: int = 6, families: Iterable[str] | str | None = None
               ) -> tuple[Approximant, ...]:
    """Distinct approximants of order <= ``max_order`` (one per function), ``none`` first.

    Parameters
    ----------
    max_order : int
        Highest order ``n`` (states per link).
    families : iterable of str or str, optional
        Family names from :data:`families` (``none, T0, P, Tn, Pi0, Pin, R(T0,1), R(T0,2),
        R(P1,1)``; case-insensitive, a string may separate them by blanks or commas).  Default:
        all.  When aliases meet, the canonical name of the first family (in that order) wins.
    """
    if not 0 <= int(max_order) <= MAX_ORDER:
        raise InputError(f"max_order must be 0..{MAX_ORDER}, got {max_order}")
    return _candidates(int(max_order), _family_arg(families))
