"""Blend scheme ``gaussian``: a Euclidean Gaussian around the linked control point (thesis 5.4).

weight = exp(-d^2 / (2 sigma^2)), d the distance to the linked end point p.
The thesis sets sigma = sqrt(dist(p, a)), a the mean of the points linked to
p; that depends on the mesh's unit, so it is taken in units of the bounding
radius R: sigma = R * sqrt(dist(p, a) / R) (docs/skeletons.md, Blend schemes), times the user's
``sigma_scale``. When the linked points sit on p itself (a joint made by
linking coincident points), dist(p, a) is the distance from p to the next
control point along the curve instead: the bone's own length sets the width.
"""

from __future__ import annotations

import numpy as np

import sdeform
from sdeform.protocols import Parameter, check_parameters


class GaussianBlend:
    name = "gaussian"
    version = "1.0"

    parameters = (Parameter("sigma_scale", float, 1.0, minimum=0.0, maximum=1e6, above_minimum=True,
                            help="factor on the Gaussian's width (the thesis' sigma)"),)

    def validate(self, **params) -> dict:
        return check_parameters(f"blend scheme {self.name!r}", self.parameters, params)

    def sigma(self, context, sigma_scale: float = 1.0) -> float:
        """The Gaussian's width for this link, in mesh units."""
        R = context.mesh.radius
        p = np.asarray(context.joint)
        dist = np.linalg.norm(p - np.mean(context.linked_points, axis=0)) if len(context.linked_points) else 0.0
        if dist < 1e-3 * R:
            cps = context.curve.rest_control_points
            neighbour = cps[1] if context.end == "start" else cps[-2]
            dist = np.linalg.norm(neighbour - p)
        return float(R * np.sqrt(max(dist, 1e-12 * R) / R) * sigma_scale)

    def precompute(self, context, sigma_scale: float = 1.0) -> np.ndarray:
        sigma = self.sigma(context, sigma_scale)
        # only where a weight may go (an end's side, often a small part of the mesh): the same
        # values there, zero elsewhere
        where = np.flatnonzero(context.allowed)
        d2 = ((context.mesh.vertices[where] - context.joint) ** 2).sum(axis=1)
        weights = np.zeros(context.mesh.n_vertices)
        # d / sigma, not d2 / sigma^2: on a tiny mesh sigma^2 underflows to 0 (0 / 0 at the joint); past
        # 40 sigma the weight is 0 in float64 anyway (exp(-800)), and q * q stays finite
        q = np.minimum(np.sqrt(d2) / sigma, 40.0)
        weights[where] = np.exp(-0.5 * q * q)
        return weights


@sdeform.hookimpl
def sdeform_blend_schemes():
    return [GaussianBlend()]
