"""The package's version: one place, imported by the archive's provenance and the report."""

__version__ = "0.2.0"
