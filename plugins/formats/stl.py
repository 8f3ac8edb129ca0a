"""Our own STL reader (binary and ASCII): the triangle count checked against the bytes present.

STL stores every triangle's three corners; the caller welds coincident
corners (``mesh_files.weld_coincident``), as it did after Open3D's reader.
"""

from __future__ import annotations

import re

import numpy as np

from sdeform import MeshError

_RECORD = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])
_VERTEX = re.compile(rb"^[ \t]*vertex[ \t]+(\S+)[ \t]+(\S+)[ \t]+(\S+)[ \t]*\r?$", re.MULTILINE | re.IGNORECASE)
_FACET = re.compile(rb"^[ \t]*facet\b", re.MULTILINE | re.IGNORECASE)


def read_stl(data: bytes, path: str) -> np.ndarray:
    """The (m, 3, 3) float64 corners of the STL file whose bytes are ``data``; MeshError naming ``path``."""
    if len(data) >= 84:
        count = int.from_bytes(data[80:84], "little")
        if len(data) == 84 + count * _RECORD.itemsize:  # binary, whatever its header says
            if count == 0:
                raise MeshError(f"{path}: the STL file has no triangles")
            records = np.frombuffer(data, dtype=_RECORD, count=count, offset=84)
            return records["corners"].astype(np.float64)
    if data.lstrip()[:5].lower() == b"solid":
        return _read_ascii(data, path)
    if len(data) < 84:
        raise MeshError(f"{path}: not an STL file ({len(data)} bytes: shorter than a binary STL header)")
    count = int.from_bytes(data[80:84], "little")
    raise MeshError(f"{path}: binary STL declares {count:,} triangles ({84 + count * _RECORD.itemsize:,} bytes) "
                    f"but the file has {len(data):,} bytes (truncated, or not an STL file)")


def _read_ascii(data: bytes, path: str) -> np.ndarray:
    found = _VERTEX.findall(data)
    facets = len(_FACET.findall(data))
    if not found:
        raise MeshError(f"{path}: the ASCII STL file has no 'vertex' lines")
    if len(found) != 3 * facets:
        raise MeshError(f"{path}: the ASCII STL file has {facets:,} facets but {len(found):,} vertex lines, "
                        "not three per facet (truncated or not a triangle STL)")
    try:
        corners = np.array(found, dtype=np.float64).reshape(-1, 3, 3)
    except ValueError:
        raise MeshError(f"{path}: the ASCII STL file has a vertex whose coordinates are not numbers") from None
    return corners
