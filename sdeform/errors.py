"""The errors sdeform raises: every one a :class:`SdeformError` naming its input."""

from __future__ import annotations


class SdeformError(Exception):
    """Base of every error a user of sdeform can cause."""


class MeshError(SdeformError):
    """A mesh is missing, unreadable, empty, degenerate or malformed."""


class CurveError(SdeformError):
    """A curve was given bad control points, indices or parameters."""


class HandleError(SdeformError):
    """A handle could not be made (a stroke that misses the mesh, bad points)."""


class CommandError(SdeformError):
    """A command was asked for something impossible (unknown curve, bad value)."""


class SessionError(SdeformError):
    """A session file is corrupt, truncated, of an unknown version or unsafe."""


class PluginError(SdeformError):
    """A plugin failed to load, clashed with another, or a component is unknown."""


class ConstraintViolation(CommandError):
    """A constraint refused an edit; the message gives its reason."""
