"""Search algorithms on a selection problem: each one file, each ``run(problem, limits)``.

* :class:`LevelScan` (``"levels"``): the exact scan level by level in added states.
* :class:`TreeScan` (``"tree"``): the same levels, each a tree of partial choices whose
  subtrees are cut by a rigorous bound; the same answers with far fewer rows scored.
* :class:`Milp` (``"milp"``): the upper-bound search (sequential MILP, every answer verified
  exactly); it proves nothing about minimality.
* :class:`Auto` (``"auto"``, the default): the level scan where it can finish, else the
  upper-bound search beside the tree scan, bounds shared.

``make(name)`` gives an algorithm by name (``"auto"``: the best available for the problem).
"""

from __future__ import annotations

from ...errors import InputError
from .base import DEFAULT_TIME_LIMIT, Algorithm, Limits, Outcome
from .auto import Auto
from .level_scan import LevelScan
from .milp import Milp
from .parallel import Workers
from .tree_scan import TreeScan

__all__ = ["Algorithm", "Limits", "Outcome", "Auto", "LevelScan", "TreeScan", "Milp",
           "ALGORITHMS", "make", "Workers",
           "DEFAULT_TIME_LIMIT"]

#: Algorithm names and their classes.
ALGORITHMS = {"auto": Auto, "levels": LevelScan, "tree": TreeScan, "milp": Milp}


def make(algorithm="auto", workers: Workers | None = None, **options) -> Algorithm:
    """An algorithm object from a name (or the object itself); ``workers``: where the exact
    scans' blocks run (:class:`~.parallel.Workers`; ignored by ``milp``, which has none).

    Examples
    --------
    >>> make("levels", exhaustive=True).exhaustive
    True
    """
    if not isinstance(algorithm, str):
        return algorithm
    name = algorithm.strip().lower()
    if name not in ALGORITHMS:
        raise InputError(f"unknown search algorithm {algorithm!r}; known: "
                         + ", ".join(ALGORITHMS))
    if workers is not None and name != "milp":
        options["workers"] = workers
    return ALGORITHMS[name](**options)
