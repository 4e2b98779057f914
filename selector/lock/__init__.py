"""Lock files: a CI gate for model changes (issues 4 and 15).

A lock file (format :data:`LOCK_FORMAT`, ``docs/json.md``) records a selection -- of one
engine, or the robust set of a batch of variants -- the settings it was scored with (a
:class:`~selector.spec.ScoringSpec`), the coefficients of every approximant it uses (so fitted
``Bm,n``/``Bwm,n`` need no refit, in any process), the per-channel gain errors, and its
provenance (tool version, date, SHA-256 of the input files).  :func:`check_lock` (one engine)
and :func:`check_variants` (a robust lock, on its variants) re-score the locked functions on the
(possibly changed) model and fail when

- the model's delays (or links, for a per-link lock) no longer match the lock,
- the locked selection no longer meets the tolerance (which channel, how much, where, and
  which delay's approximant matters most),
- a selection with fewer added states now meets it (which one), or
- the recorded per-channel gain errors do not reproduce (other channels, or errors moved by
  more than :data:`ERROR_DRIFT` of the tolerance): the lock no longer describes the model.

The re-scoring uses the recorded coefficients only; the search for a cheaper selection is a
search of the changed model (its band-optimal candidates come from the fit cache, or are fitted).

:func:`read_lock` validates every field (unknown keys, types, ranges, the approximant names,
their coefficients, the recorded errors); a malformed lock is a one-line
:class:`~selector.errors.InputError` naming the file and the field.  Locks of the previous
format (``selector-lock/1``: names, coefficients of fitted ones only, no provenance) are read
as well.
"""

from .check import ERROR_DRIFT, LockCheck, check_lock, check_variants
from .read import LOCK_FORMAT, MAX_LOCK_BYTES, READ_FORMATS, Lock, LockVariant, read_lock
from .write import lock_record, write_lock

__all__ = ["LOCK_FORMAT", "READ_FORMATS", "Lock", "LockVariant", "LockCheck", "lock_record",
           "write_lock", "read_lock", "check_lock", "check_variants", "ERROR_DRIFT",
           "MAX_LOCK_BYTES"]
