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


class KeyframeError(CommandError):
    """A key or an animation was asked for something impossible (a bad time, no key there, no keys)."""


class ConstraintViolation(CommandError):
    """A constraint refused an edit; the message gives its reason."""


def first_frame_in(exc: BaseException, codes: dict):
    """``codes[code]`` for the outermost frame of ``exc``'s traceback whose code object is a key of
    ``codes`` (functions' ``__code__``), or None: which of several callables raised it."""
    tb = exc.__traceback__
    while tb is not None:
        found = codes.get(tb.tb_frame.f_code)
        if found is not None:
            return found
        tb = tb.tb_next
    return None
