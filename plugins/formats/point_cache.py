"""PC2 point caches (``.pc2``): the writer (through ``animation_files``) and a reader.

PC2 (3ds Max's Point Cache 2, read by Blender's Mesh Cache modifier, Maya
and Houdini) is a 32-byte little-endian header and then every frame's vertex
positions as float32 x, y, z, frame after frame::

    char[12] "POINTCACHE2\\0"; int32 version (1); int32 points;
    float32 start frame; float32 sample rate (frames between samples); int32 samples

sdeform writes start frame = the first frame's number (frame k is at k / fps
seconds) and sample rate 1. The cache holds positions only: the rest mesh
(written beside it by ``Document.export_animation``) gives the faces and the
vertex order the cache follows (docs/animation.md).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from sdeform import MeshError
from sdeform.fileio import read_regular_file

MAGIC = b"POINTCACHE2\0"
HEADER = np.dtype([("magic", "S12"), ("version", "<i4"), ("points", "<i4"), ("start", "<f4"),
                   ("rate", "<f4"), ("samples", "<i4")])


@dataclass(frozen=True)
class PointCache:
    """A PC2 file read back: ``positions`` (samples, points, 3) float32, the header's start frame and rate."""

    start_frame: float
    sample_rate: float
    positions: np.ndarray

    @property
    def n_frames(self) -> int:
        return self.positions.shape[0]

    @property
    def n_points(self) -> int:
        return self.positions.shape[1]


def write_pc2(tmp: str, animation) -> None:
    """Stream the animation's frames into a PC2 file at ``tmp``."""
    n = animation.mesh.n_vertices
    if n >= 2**31:
        raise MeshError(f"{tmp}: PC2 holds at most 2^31 - 1 points, the mesh has {n}")
    header = np.zeros((), dtype=HEADER)
    header["magic"], header["version"], header["points"] = MAGIC, 1, n
    header["start"], header["rate"], header["samples"] = float(animation.frames[0]), 1.0, len(animation.frames)
    with open(tmp, "wb") as stream:
        stream.write(header.tobytes())
        for positions in animation.frame_positions():
            stream.write(np.ascontiguousarray(positions, dtype="<f4").tobytes())


def read_pc2(path) -> PointCache:
    """The point cache in ``path``; MeshError naming the file for anything but a whole, valid PC2 file."""
    data = read_regular_file(path, MeshError, what="point cache")
    name = os.fsdecode(os.fspath(path))
    if len(data) < HEADER.itemsize:
        raise MeshError(f"{name}: a PC2 file starts with a {HEADER.itemsize}-byte header; it has {len(data)} bytes")
    header = np.frombuffer(data, dtype=HEADER, count=1)[0]
    if bytes(data[:12]) != MAGIC:
        raise MeshError(f"{name}: not a PC2 point cache (it does not start with 'POINTCACHE2')")
    points, samples = int(header["points"]), int(header["samples"])
    if header["version"] != 1 or points < 1 or samples < 0:
        raise MeshError(f"{name}: PC2 header of version {int(header['version'])}, {points} points, {samples} "
                        "samples is not valid")
    start, rate = float(header["start"]), float(header["rate"])
    if not (np.isfinite(start) and np.isfinite(rate) and rate > 0):
        raise MeshError(f"{name}: PC2 start frame {start} or sample rate {rate} is not valid")
    need = HEADER.itemsize + samples * points * 12
    if len(data) != need:
        raise MeshError(f"{name}: {samples} samples of {points} points need {need} bytes; the file has {len(data)}")
    positions = np.frombuffer(data, dtype="<f4", offset=HEADER.itemsize).reshape(samples, points, 3)
    return PointCache(start, rate, positions.astype(np.float32))
