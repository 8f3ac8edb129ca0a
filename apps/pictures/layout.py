"""Pictures side by side with captions, in a built-in 5 x 7 bitmap font (no imaging library needed)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .items import RenderError, rgb

# A 5x7 bitmap font (rows top to bottom, 5 bits each, high bit left): enough for labels without
# an imaging library. Lower case letters are drawn as capitals.
_FONT = {
    "A": "0E11111F111111", "B": "1E11111E11111E", "C": "0E11101010110E",
    "D": "1C12111111121C", "E": "1F10101E10101F", "F": "1F10101E101010",
    "G": "0E11101711110F", "H": "1111111F111111", "I": "0E04040404040E",
    "J": "0702020202120C", "K": "11121418141211", "L": "1010101010101F",
    "M": "111B1515111111", "N": "11111915131111", "O": "0E11111111110E", "P": "1E11111E101010",
    "Q": "0E11111115120D", "R": "1E11111E141211", "S": "0F10100E01011E", "T": "1F040404040404",
    "U": "1111111111110E", "V": "11111111110A04", "W": "1111111515150A", "X": "11110A040A1111",
    "Y": "11110A04040404", "Z": "1F01020408101F", "0": "0E11131519110E", "1": "040C040404040E",
    "2": "0E11010204081F", "3": "1F02040201110E", "4": "02060A121F0202", "5": "1F101E0101110E",
    "6": "0608101E11110E", "7": "1F010204080808", "8": "0E11110E11110E", "9": "0E11110F01020C",
    " ": "00000000000000", "+": "0004041F040400", "-": "0000001F000000", ".": "00000000000C0C",
    ",": "000000000C0408", ":": "000C0C000C0C00", "/": "00010204081000", "(": "02040808080402",
    ")": "08040202020408", "_": "0000000000001F", "=": "00001F001F0000", "%": "18190204081303",
    "°": "0C12120C000000", "'": "0C0C0400000000",
}

#: Caption colour: near black.
TEXT_COLOR = (0.15, 0.15, 0.18)


def _glyph(ch: str) -> np.ndarray:
    code = _FONT.get(ch.upper(), _FONT["-"])
    rows = [int(code[i:i + 2], 16) for i in range(0, 14, 2)]
    return np.array([[(r >> (4 - b)) & 1 for b in range(5)] for r in rows], dtype=bool)


def text_mask(text: str, scale: int = 3) -> np.ndarray:
    """(h, w) bool mask of ``text`` in the built-in 5x7 font, each font pixel ``scale`` pixels wide."""
    if not text:
        return np.zeros((7 * scale, 0), bool)
    glyphs = [np.pad(_glyph(ch), ((0, 0), (0, 1))) for ch in text]
    mask = np.concatenate(glyphs, axis=1)[:, :-1]
    return np.kron(mask, np.ones((scale, scale), bool))


def draw_text(image: np.ndarray, text: str, x: int, y: int, color=TEXT_COLOR, scale: int = 3) -> None:
    """Draw ``text`` into ``image`` (H, W, 3) uint8 in place, its top-left corner at pixel (x, y)."""
    mask = text_mask(text, scale)
    h, w = mask.shape
    x0, y0 = max(int(x), 0), max(int(y), 0)
    x1, y1 = min(int(x) + w, image.shape[1]), min(int(y) + h, image.shape[0])
    if x1 <= x0 or y1 <= y0:
        return
    sub = mask[y0 - int(y):y1 - int(y), x0 - int(x):x1 - int(x)]
    region = image[y0:y1, x0:x1]
    region[sub] = np.round(rgb(color, "text color") * 255).astype(np.uint8)


def side_by_side(images: Sequence[np.ndarray], labels: Sequence[str] | None = None, gap: int = 0,
                 label_scale: int | None = None, background=(1.0, 1.0, 1.0)) -> np.ndarray:
    """One (H, sum W, 3) uint8 image of ``images`` in a row, each optionally captioned at its top-left."""
    if len(images) == 0:
        raise RenderError("side_by_side needs at least one image")
    imgs = [np.asarray(im) for im in images]
    for i, im in enumerate(imgs):
        if im.dtype != np.uint8 or im.ndim != 3 or im.shape[2] != 3:
            raise RenderError(f"side_by_side image {i} must be (H, W, 3) uint8, got {im.shape} {im.dtype}")
    if labels is not None and len(labels) != len(imgs):
        raise RenderError(f"side_by_side got {len(labels)} labels for {len(imgs)} images")
    height = max(im.shape[0] for im in imgs)
    fill = np.round(rgb(background, "background") * 255).astype(np.uint8)
    panels = []
    for i, im in enumerate(imgs):
        panel = np.empty((height, im.shape[1], 3), np.uint8)
        panel[:] = fill
        panel[:im.shape[0]] = im
        if labels is not None and labels[i]:
            scale = label_scale or max(2, height // 160)
            draw_text(panel, str(labels[i]), 4 * scale, 4 * scale, scale=scale)
        panels.append(panel)
        if gap and i < len(imgs) - 1:
            spacer = np.empty((height, gap, 3), np.uint8)
            spacer[:] = fill
            panels.append(spacer)
    return np.concatenate(panels, axis=1)
