"""Read-only arrays: the array fields of the frozen data objects passed between stages.

Examples
--------
>>> a = frozen([1, 2])
>>> a.dtype, a.flags.writeable
(dtype('float64'), False)
"""

from __future__ import annotations

import numpy as np

__all__ = ["frozen"]


def frozen(a, dtype=float) -> np.ndarray:
    """A read-only copy of ``a`` as an array of ``dtype``."""
    a = np.array(a, dtype=dtype)
    a.setflags(write=False)
    return a
