"""Persistent cache of band-optimal fits: one small JSON file per (m, n, band, weights).

Where: ``$SELECTOR_CACHE_DIR`` if set (``off`` disables the cache), else
``$XDG_CACHE_HOME/selector`` or ``~/.cache/selector``; the fits live in its ``band-fits/``
folder.  The file name is a hash of the key (with :data:`METHOD_VERSION`, so a changed method
never reads old fits); the file repeats the key and carries a SHA-256 digest of its payload.

Safety: a file is written under a temporary name in the same folder and renamed over the final
one (:func:`os.replace`, atomic), so a reader -- in this or another process -- sees either no
entry or a complete one; processes that fit the same key write identical content.  An entry
that cannot be read, does not parse, has another key, fails its digest or is not a valid fit
(coefficient lengths, ``F(0) = 1``, Hurwitz denominator) counts as absent: the fit is redone and
the entry rewritten.  A cache that cannot be written (read-only, full) is skipped silently: it
only saves time.  Floats are stored by ``repr`` (JSON), which round-trips them exactly.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from .fitter import BandFit
from .starts import hurwitz

__all__ = ["METHOD_VERSION", "cache_dir", "load", "save"]

#: Bumped whenever the fitting method changes what it returns.
METHOD_VERSION = 2
_FOLDER = "band-fits"


def cache_dir() -> Path | None:
    """The folder of the persistent fits, or None when ``SELECTOR_CACHE_DIR=off``.

    Read from the environment at every call, so a process (or a test) can redirect it.

    Examples
    --------
    >>> cache_dir() is None or cache_dir().name == "band-fits"
    True
    """
    env = os.environ.get("SELECTOR_CACHE_DIR", "").strip()
    if env.lower() == "off":
        return None
    if env:
        root = Path(env).expanduser()
    else:
        xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
        root = (Path(xdg) if xdg else Path.home() / ".cache") / "selector"
    return root / _FOLDER


def _key(m, n, band, weights) -> list:
    return [METHOD_VERSION, int(m), int(n), float(band),
            None if weights is None else [float(w) for w in weights]]


def _path(folder: Path, key) -> Path:
    digest = hashlib.sha256(json.dumps(key).encode()).hexdigest()[:40]
    return folder / f"{digest}.json"


def _payload(fit: BandFit) -> dict:
    return {"m": fit.m, "n": fit.n, "band": fit.band, "num": [float(v) for v in fit.num],
            "den": [float(v) for v in fit.den], "error": fit.error, "start": fit.start,
            "start_error": fit.start_error, "iterations": fit.iterations,
            "weights": None if fit.weights is None else list(fit.weights)}


def _digest(key, payload) -> str:
    return hashlib.sha256(json.dumps([key, payload], sort_keys=True).encode()).hexdigest()


def _valid(fit: BandFit) -> bool:
    num, den = fit.num, fit.den
    return (num.shape == (fit.m + 1,) and den.shape == (fit.n + 1,)
            and np.all(np.isfinite(num)) and np.all(np.isfinite(den))
            and num[0] == 1.0 and den[0] == 1.0 and hurwitz(den)
            and np.isfinite(fit.error) and fit.error >= 0)


def load(m: int, n: int, band: float, weights=None) -> BandFit | None:
    """The cached fit of the key, or None (no cache, no entry, or an entry not to be trusted).

    Examples
    --------
    >>> load(1, 1, 2.0) is None or load(1, 1, 2.0).name == "B1,1@2"
    True
    """
    folder = cache_dir()
    if folder is None:
        return None
    key = _key(m, n, band, weights)
    try:
        data = json.loads(_path(folder, key).read_text(encoding="utf-8"))
        p = data["fit"]
        if data["key"] != key or data["digest"] != _digest(key, p):
            return None
        num, den = np.array(p["num"], float), np.array(p["den"], float)
        num.setflags(write=False)
        den.setflags(write=False)
        fit = BandFit(m=int(p["m"]), n=int(p["n"]), band=float(p["band"]), num=num, den=den,
                      error=float(p["error"]), start=str(p["start"]),
                      start_error=float(p["start_error"]), iterations=int(p["iterations"]),
                      weights=None if p["weights"] is None else tuple(map(float, p["weights"])))
    except (OSError, ValueError, KeyError, TypeError, IndexError):
        return None
    if (fit.m, fit.n, fit.band, fit.weights) != (m, n, band, weights) or not _valid(fit):
        return None
    return fit


def save(fit: BandFit) -> bool:
    """Write ``fit`` atomically; False when there is no cache or it cannot be written.

    Examples
    --------
    >>> from selector.approximants.band.fitter import fit
    >>> save(fit(1, 1, 2.0))
    True
    """
    folder = cache_dir()
    if folder is None:
        return False
    key = _key(fit.m, fit.n, fit.band, fit.weights)
    payload = _payload(fit)
    text = json.dumps({"key": key, "fit": payload, "digest": _digest(key, payload)})
    tmp = None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("w", encoding="utf-8", dir=folder, prefix=".tmp-",
                                         suffix=".json", delete=False) as fh:
            tmp = fh.name
            fh.write(text)
        os.replace(tmp, _path(folder, key))
        return True
    except OSError:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        return False
