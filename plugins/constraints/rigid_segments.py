"""Constraint ``rigid-segments``: straight bones that bend only at the control points.

Thesis chapter 7 (figure 7.4), docs/constraints.md: every segment between two
neighbouring control points is a cubic Hermite curve whose tangent at each
control point is that point's Catmull-Rom tangent scaled down by
``tangent_scale`` (default 0.1). The tangent stays shared by the two segments
meeting at a control point, so the curve is still C1 and the frame
propagation never meets a corner; the segments are almost straight and turn
quickly, but smoothly, near the joints. (Chord tangents would leave a corner
at every joint, where a 90 degree turn makes the propagated v vanish.)

The constraint only reshapes the curve: the core evaluates the rest curve
and the deformed curve with the same tangents, so the binding follows the
reshaped curve and toggling the constraint rebuilds it.
"""

from __future__ import annotations

import numpy as np

import sdeform
from sdeform.protocols import Parameter, check_parameters

VERSION = "1.0"

#: Default factor on the Catmull-Rom tangents (thesis: "small tangent vectors").
DEFAULT_TANGENT_SCALE = 0.1


class RigidSegments:
    """Hermite segments with shortened Catmull-Rom tangents (straight limb bones)."""

    name = "rigid-segments"
    version = VERSION
    parameters = (Parameter("tangent_scale", float, DEFAULT_TANGENT_SCALE, minimum=0.0, maximum=1.0,
                            above_minimum=True,
                            help="factor on the Catmull-Rom tangents: 1 is the plain curve, smaller gives "
                                 "straighter bones and sharper joints"),)

    def validate(self, **params) -> dict:
        """The checked parameters: ``tangent_scale`` in (0, 1]; raises CommandError."""
        return check_parameters(f"constraint {self.name!r}", self.parameters, params)

    def tangents(self, control_points: np.ndarray, tangents: np.ndarray,
                 tangent_scale: float = DEFAULT_TANGENT_SCALE, **_) -> np.ndarray:
        """(k, 3) the incoming (Catmull-Rom) tangents times ``tangent_scale``."""
        return np.asarray(tangents, dtype=np.float64) * float(tangent_scale)


@sdeform.hookimpl
def sdeform_constraints():
    return [RigidSegments()]
