"""Blend scheme ``rings``: a Gaussian of the ring-geodesic distance (thesis 6.4.1, docs/skeletons.md).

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
from sdeform.protocols import Parameter, check_parameters
from sdeform.regions import vertex_rings
from sdeform.rings import default_sigma, ring_falloff


class RingsBlend:
    name = "rings"
    version = "1.0"

    parameters = (Parameter("max_rings", int, 8, minimum=1, maximum=100000,
                            help="rings of triangles the blend reaches into the linked side"),
                  Parameter("sigma", float, None, minimum=0.0, maximum=1e6, above_minimum=True,
                            help="width of the Gaussian in rings (default (max_rings + 1) / 2)"))

    def validate(self, **params) -> dict:
        checked = check_parameters(f"blend scheme {self.name!r}", self.parameters, params)
        if checked["sigma"] is None:
            checked["sigma"] = default_sigma(checked["max_rings"])
        return checked

    def precompute(self, context, max_rings: int = 8, sigma: float | None = None) -> np.ndarray:
        sigma = default_sigma(max_rings) if sigma is None else sigma
        rings = vertex_rings(context.mesh, context.seeds, context.allowed, max_rings)
        return ring_falloff(rings, max_rings, sigma)


@sdeform.hookimpl
def sdeform_blend_schemes():
    return [RingsBlend()]
