"""The version of sdeform (one place: the package, sessions and the CLI read it here)."""

__version__ = "0.1.0"
