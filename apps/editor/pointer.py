"""Where the mouse pointer is on the screen, asked of the X server (Linux/X11; None elsewhere).

Open3D 0.20 does not tell an app which widget has the keyboard, and its window
sees every key before the widgets do. The editor's single-key shortcuts (1-4, K, R,
F, ...) must not swallow the digits typed into the side panel's number fields, so
the window asks where the pointer is: over the panel, plain keys go to the panel.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os


class PointerQuery:
    """``position()`` is the pointer's (x, y) on the screen, or None where that cannot be asked."""

    def __init__(self):
        self._x11 = None
        self._display = None
        self._root = None
        name = ctypes.util.find_library("X11")
        if name is None or not os.environ.get("DISPLAY"):
            return
        try:
            x11 = ctypes.cdll.LoadLibrary(name)
            x11.XOpenDisplay.restype = ctypes.c_void_p
            x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
            x11.XDefaultRootWindow.restype = ctypes.c_ulong
            x11.XDefaultRootWindow.argtypes = [ctypes.c_void_p]
            ulong, c_int, c_uint = ctypes.c_ulong, ctypes.c_int, ctypes.c_uint
            x11.XQueryPointer.argtypes = [ctypes.c_void_p, ulong, ctypes.POINTER(ulong), ctypes.POINTER(ulong),
                                          ctypes.POINTER(c_int), ctypes.POINTER(c_int), ctypes.POINTER(c_int),
                                          ctypes.POINTER(c_int), ctypes.POINTER(c_uint)]
            display = x11.XOpenDisplay(None)
        except (OSError, AttributeError):
            return
        if not display:
            return
        self._x11, self._display = x11, display
        self._root = x11.XDefaultRootWindow(display)

    def position(self) -> tuple[int, int] | None:
        """The pointer's position in screen pixels, or None (no X display)."""
        if self._x11 is None:
            return None
        root, child = ctypes.c_ulong(), ctypes.c_ulong()
        rx, ry, wx, wy = ctypes.c_int(), ctypes.c_int(), ctypes.c_int(), ctypes.c_int()
        mask = ctypes.c_uint()
        ok = self._x11.XQueryPointer(self._display, self._root, ctypes.byref(root), ctypes.byref(child),
                                     ctypes.byref(rx), ctypes.byref(ry), ctypes.byref(wx), ctypes.byref(wy),
                                     ctypes.byref(mask))
        return (rx.value, ry.value) if ok else None
