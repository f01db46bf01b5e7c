"""The version of jghks (one place: the package, the CLI and the batch cache key read it)."""

__version__ = "0.3.0"
