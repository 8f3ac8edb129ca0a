"""PNG files: writing with zlib alone, reading any PNG through Open3D."""

from __future__ import annotations

import os
import struct
import zlib

import numpy as np

from sdeform.fileio import write_bytes_atomically

from .items import RenderError


def save_png(path, image) -> None:
    """Write an (H, W, 3) or (H, W, 4) uint8 image, or (H, W) grey, as a PNG file."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise RenderError(f"save_png needs a uint8 image, got {img.dtype}")
    if img.ndim == 2:
        img = img[..., None]
    if img.ndim != 3 or img.shape[2] not in (1, 3, 4) or img.shape[0] == 0 or img.shape[1] == 0:
        raise RenderError(f"save_png needs an (H, W), (H, W, 3) or (H, W, 4) image, got shape {np.shape(image)}")
    h, w, c = img.shape
    color_type = {1: 0, 3: 2, 4: 6}[c]
    # Filter type 0 (none) on every row: the byte in front of each row.
    raw = np.concatenate([np.zeros((h, 1), np.uint8), img.reshape(h, w * c)], axis=1).tobytes()

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, color_type, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as exc:
        raise RenderError(f"{path}: cannot write the image ({exc.strerror or exc})") from None
    # Atomically, and only onto a regular file: a pipe at ``path`` would block, a device be written into.
    write_bytes_atomically(path, png, RenderError)


def read_png(path) -> np.ndarray:
    """Read a PNG file into an (H, W, 3) uint8 array.

    Through Open3D's image reader: any PNG (other tools' files use the row
    filters that a numpy decoder could only undo pixel by pixel).
    """
    import open3d as o3d

    path = os.fspath(path)
    if not os.path.exists(path):
        raise RenderError(f"{path}: no such image")
    img = np.asarray(o3d.io.read_image(path))
    if img.size == 0:
        raise RenderError(f"{path}: not a readable image")
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    return np.ascontiguousarray(img[..., :3])
