"""Where the mouse pointer is, and what a screen pixel shows, asked of the X server (Linux/X11; None elsewhere).

Open3D 0.20 does not tell an app which widget has the keyboard, and its window
sees every key before the widgets do. The editor's single-key shortcuts (1-4, K, R,
F, ...) must not swallow the digits typed into the side panel's number fields, so
the window asks where the pointer is: over the panel, plain keys go to the panel.

The window also reads back one pixel of its 3D view, the frame marker
(:mod:`~.latency`), to know which frame the user sees.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os


class _XImage(ctypes.Structure):
    """The leading fields of Xlib's XImage (enough to read a ZPixmap's pixels)."""

    _fields_ = [("width", ctypes.c_int), ("height", ctypes.c_int), ("xoffset", ctypes.c_int),
                ("format", ctypes.c_int), ("data", ctypes.c_void_p), ("byte_order", ctypes.c_int),
                ("bitmap_unit", ctypes.c_int), ("bitmap_bit_order", ctypes.c_int), ("bitmap_pad", ctypes.c_int),
                ("depth", ctypes.c_int), ("bytes_per_line", ctypes.c_int), ("bits_per_pixel", ctypes.c_int)]


_ALL_PLANES, _Z_PIXMAP = 0xFFFFFFFF, 2


class PointerQuery:
    """``position()`` is the pointer's (x, y) on the screen, ``pixel(x, y)`` a screen pixel's RGB;
    None where that cannot be asked."""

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
            x11.XGetImage.restype = ctypes.POINTER(_XImage)
            x11.XGetImage.argtypes = [ctypes.c_void_p, ulong, c_int, c_int, c_uint, c_uint, ulong, c_int]
            x11.XFree.argtypes = [ctypes.c_void_p]
            for fn in (x11.XDefaultScreen, x11.XDisplayWidth, x11.XDisplayHeight):
                fn.restype = c_int
            x11.XDefaultScreen.argtypes = [ctypes.c_void_p]
            x11.XDisplayWidth.argtypes = x11.XDisplayHeight.argtypes = [ctypes.c_void_p, c_int]
            display = x11.XOpenDisplay(None)
        except (OSError, AttributeError):
            return
        if not display:
            return
        self._x11, self._display = x11, display
        self._root = x11.XDefaultRootWindow(display)
        screen = x11.XDefaultScreen(display)
        self._size = (x11.XDisplayWidth(display, screen), x11.XDisplayHeight(display, screen))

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

    def pixel(self, x: int, y: int) -> tuple[int, int, int] | None:
        """The (r, g, b) 0-255 the screen shows at (x, y), or None (no X display, off screen, not 24/32 bit)."""
        # Outside the screen XGetImage fails with BadMatch, which Xlib's default handler makes fatal.
        if self._x11 is None or not (0 <= x < self._size[0] and 0 <= y < self._size[1]):
            return None
        image = self._x11.XGetImage(self._display, self._root, int(x), int(y), 1, 1, _ALL_PLANES, _Z_PIXMAP)
        if not image:
            return None
        try:
            im = image.contents
            if im.bits_per_pixel != 32 or not im.data:
                return None
            value = ctypes.c_uint32.from_address(im.data).value
            return (value >> 16) & 255, (value >> 8) & 255, value & 255
        finally:
            if image.contents.data:
                self._x11.XFree(image.contents.data)
            self._x11.XFree(image)
