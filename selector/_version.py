"""The tool's version: one place, read by the package, the provenance records and packaging."""

__version__ = "0.3.0"
