"""Contours and suggestive contours select the faces rtsc 1.6 selects with its defaults.

The oracle below is written from the definition (issue 18), face by face in
plain Python, apart from :mod:`sdeform.lines`: per vertex, v the unit vector
to the eye, u = v.e1, w = v.e2, kr = k1 u^2 + k2 w^2 (kappa_r sin^2),
the derivative test num / den with num = (u^2 (u P + 3 w Q) + w^2 (3 u S + w T))
/ sin^2 - 2 (n.v) tau_r^2 - (0.01 / feature_size^2) (n.v), tau_r =
(k2 - k1) u w / sin^2, den = n.v; feature_size = min(0.01 / (10th
percentile of |k1|, |k2|), 0.05 R). A face has a suggestive contour when it
is not a back face (some corner n.v > 0), kr changes sign in it, and the
test holds somewhere on the zero crossing (num and den of the same sign);
a contour when n.v changes sign and kr >= 0 somewhere on the crossing.
"""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from sdeform.curvature import curvature
from sdeform.lines import extract_lines

SUG_THRESH = 0.01


def oracle_feature_size(mesh) -> float:
    c = curvature(mesh)
    used = np.zeros(mesh.n_vertices, dtype=bool)
    used[mesh.faces.ravel()] = True
    samples = np.sort(np.abs(np.concatenate([c.k1[used], c.k2[used]])))
    tenth = samples[int(0.1 * len(samples))]
    return min(0.01 / tenth, 0.05 * mesh.bounding_sphere[1])


def per_vertex(mesh, eye):
    c = curvature(mesh)
    view = np.asarray(eye, dtype=float) - mesh.vertices
    view /= np.linalg.norm(view, axis=1, keepdims=True)
    ndotv = np.sum(view * c.normals, axis=1)
    u = np.sum(view * c.pdir1, axis=1)
    w = np.sum(view * c.pdir2, axis=1)
    kr = c.k1 * u ** 2 + c.k2 * w ** 2
    sin2 = u ** 2 + w ** 2
    P, Q, S, T = c.dcurv.T
    tau = (c.k2 - c.k1) * u * w / sin2
    fs = oracle_feature_size(mesh)
    num = (u ** 2 * (u * P + 3 * w * Q) + w ** 2 * (3 * u * S + w * T)) / sin2 - 2 * ndotv * tau ** 2 \
        - SUG_THRESH / fs ** 2 * ndotv
    return ndotv, kr, num, ndotv


def crossing_passes(val, num, den, corners) -> bool:
    """Does the zero crossing of ``val`` in the face ``corners`` pass num/den >= 0 somewhere?"""
    vals = [val[i] for i in corners]
    for k in range(3):  # the corner whose sign differs from the two others
        a, b, c = corners[k], corners[(k + 1) % 3], corners[(k + 2) % 3]
        if (val[a] < 0 and val[b] >= 0 and val[c] >= 0) or (val[a] > 0 and val[b] <= 0 and val[c] <= 0):
            break
    else:
        raise AssertionError(f"no sign change in {vals}")
    tb = val[a] / (val[a] - val[b])
    tc = val[a] / (val[a] - val[c])
    n1, n2 = num[a] + tb * (num[b] - num[a]), num[a] + tc * (num[c] - num[a])
    d1, d2 = (den[a] + tb * (den[b] - den[a]), den[a] + tc * (den[c] - den[a])) if den is not None else (1.0, 1.0)
    if (n1 >= 0) == (d1 >= 0) or (n2 >= 0) == (d2 >= 0):
        return True
    # both ends invalid: valid in between only if num and den both change sign, at different places
    if (n1 >= 0) != (n2 >= 0) and (d1 >= 0) != (d2 >= 0):
        return n1 / (n1 - n2) != d1 / (d1 - d2)
    return False


def oracle_faces(mesh, eye):
    ndotv, kr, num, den = per_vertex(mesh, eye)
    contour, suggestive = set(), set()
    for f, (i, j, k) in enumerate(mesh.faces.tolist()):
        corners = (i, j, k)
        # contours: n.v = 0, trimmed where kr < 0 (a face with kr <= 0 at every corner draws nothing)
        nv = [ndotv[x] for x in corners]
        if max(nv) > 0 and min(nv) < 0 and max(kr[x] for x in corners) > 0:
            if crossing_passes(ndotv, kr, None, corners):
                contour.add(f)
        # suggestive contours: back faces culled, kr = 0 with the derivative test
        krs = [kr[x] for x in corners]
        if max(nv) <= 0 or not (max(krs) > 0 and min(krs) < 0):
            continue
        if all(num[x] <= 0 and den[x] >= 0 for x in corners) or all(num[x] >= 0 and den[x] <= 0 for x in corners):
            continue
        if crossing_passes(kr, num, den, corners):
            suggestive.add(f)
    return contour, suggestive


VIEWS = {"front": (0.0, 0.0, 1.0), "side": (1.0, 0.15, 0.0), "above": (-0.6, 0.8, 0.5)}


@pytest.mark.models
@pytest.mark.parametrize("name", ["cow.obj", "homer.obj"])
def test_selected_faces_agree_with_an_rtsc_oracle(models, name):
    mesh = sdeform.load_mesh(models(name))
    center, R = mesh.bounding_sphere
    assert curvature(mesh).feature_size == pytest.approx(oracle_feature_size(mesh), rel=1e-12)
    for view, direction in VIEWS.items():
        d = np.asarray(direction) / np.linalg.norm(direction)
        eye = center + 3.5 * R * d
        lines = extract_lines(mesh, sdeform.Camera.look_at(eye, center))
        ours_c = set(lines.faces[lines.kind == "contour"].tolist())
        ours_s = set(lines.faces[lines.kind == "suggestive"].tolist())
        want_c, want_s = oracle_faces(mesh, eye)
        assert len(want_s) > 50 and len(want_c) > 50, (view, len(want_c), len(want_s))
        assert ours_c == want_c, (view, sorted(ours_c ^ want_c)[:10])
        assert ours_s == want_s, (view, sorted(ours_s ^ want_s)[:10])

