"""The package version (one place: the run folders' provenance and the facade read it)."""

__version__ = "0.1.0"
