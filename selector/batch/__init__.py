"""Batch studies: engine variants (:mod:`.sweep`) and their selections plus the robust set
(:mod:`.runner`: joblib processes, threads or a Dask cluster)."""

from .runner import BACKENDS, BatchResult, BatchSettings, CachedSolve, VariantResult, run_batch
from .sweep import Sweep, Variant, read_sweep, variants_from_files

__all__ = ["run_batch", "BatchSettings", "BatchResult", "VariantResult", "CachedSolve",
           "BACKENDS", "Sweep", "Variant", "read_sweep", "variants_from_files"]
