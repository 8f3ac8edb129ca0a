"""Blend scheme ``rings``: a Gaussian of the ring-geodesic distance (thesis 6.4.1, DESIGN 2.5).

Breadth-first rings grow from the curve's ROI border into the linked end's
side, through vertices that may take weight only: they stop at
``max_rings`` and where other curves' ROIs begin, so two parts close in
space but far along the surface do not influence each other (unlike
``gaussian``). The weight is a Gaussian of the ring index, shifted so it
reaches exactly 0 one ring past ``max_rings`` (no step where rings stop).
"""

from __future__ import annotations

import numpy as np

import sdeform
from sdeform.errors import CommandError
from sdeform.regions import vertex_rings


def ring_falloff(rings: np.ndarray, max_rings: int, sigma: float) -> np.ndarray:
    """(n,) weights: 1 on ring 0, a Gaussian in the ring index, 0 from ring max_rings+1 on and at -1."""
    g_end = np.exp(-((max_rings + 1) ** 2) / (2.0 * sigma * sigma))
    k = rings.astype(np.float64)
    w = (np.exp(-(k * k) / (2.0 * sigma * sigma)) - g_end) / (1.0 - g_end)
    return np.where(rings >= 0, np.clip(w, 0.0, 1.0), 0.0)


class RingsBlend:
    name = "rings"
    version = "1.0"

    def validate(self, max_rings: int = 8, sigma: float | None = None, **extra) -> dict:
        if extra:
            raise CommandError(f"blend scheme 'rings': unknown parameters {sorted(extra)}")
        if isinstance(max_rings, bool) or not isinstance(max_rings, (int, np.integer)) or max_rings < 1:
            raise CommandError(f"rings max_rings must be a positive integer, got {max_rings!r}")
        if sigma is None:
            sigma = 0.5 * (int(max_rings) + 1)
        try:
            sigma = float(sigma)
        except (TypeError, ValueError):
            raise CommandError(f"rings sigma must be a number, got {sigma!r}") from None
        if not (np.isfinite(sigma) and sigma > 0):
            raise CommandError(f"rings sigma must be positive, got {sigma!r}")
        return {"max_rings": int(max_rings), "sigma": sigma}

    def precompute(self, context, max_rings: int = 8, sigma: float | None = None) -> np.ndarray:
        sigma = 0.5 * (max_rings + 1) if sigma is None else sigma
        rings = vertex_rings(context.mesh, context.seeds, context.allowed, max_rings)
        return ring_falloff(rings, max_rings, sigma)


@sdeform.hookimpl
def sdeform_blend_schemes():
    return [RingsBlend()]
