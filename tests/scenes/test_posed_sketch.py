"""Issue 13: a curve sketched over a part another curve has posed binds to the pose and moves nothing.

The report: on the horse, a leg bent and a body curve sketched across it afterwards took the leg's
top over and snapped it back to rest (a spike). Now the stroke is cast on the posed surface, the
curve binds to the mesh as posed, and what it takes over stays exactly where it was.
"""

from __future__ import annotations

import numpy as np
import pytest

import sdeform

pytest.importorskip("open3d")

from horse_walk import KNEE, STROKES, X, cameras  # noqa: E402
from scene_kit import rotation  # noqa: E402


@pytest.fixture(scope="module")
def mesh():
    from sdeform_test_support import model_path

    return sdeform.load_mesh(model_path("horse.ply"))


def add(doc, cams, name):
    s = STROKES[name]
    return doc.add_handle(s.source, stroke=s.pixels, camera=cams[s.view], n_points=s.n_points)[0]


def test_a_body_sketched_across_a_bent_leg_moves_no_vertex_until_it_is_edited(mesh, tmp_path):
    cams = cameras(mesh)
    doc = sdeform.Document(mesh)
    leg = add(doc, cams, "fore_right")
    doc.rotate_joint(leg, 1, rotation(25, X))
    doc.rotate_joint(leg, KNEE, rotation(-75, X))
    before = doc.positions.copy()
    body = add(doc, cams, "body")
    owner = doc.deformer.owners(list(doc.curves.values()))
    posed = np.abs(before - mesh.vertices).max(axis=1) > 0
    assert ((owner == body) & posed).sum() > 1000  # the top of the leg, posed, is the body's now
    assert np.abs(doc.positions - before).max() <= 1e-9 * mesh.radius
    made = doc.positions.copy()
    doc.set_twist(body, 3, 0.3)  # a twist in the middle of the body: its ends stay
    moved = np.abs(doc.positions - made).max(axis=1) > 0
    assert moved.sum() > 1000 and (doc.curves[body].region[moved] == sdeform.ROI).all()
    doc.save(tmp_path / "walk.sdeform")
    again = sdeform.open_session(tmp_path / "walk.sdeform")
    assert again.positions.tobytes() == doc.positions.tobytes()
    doc.undo()
    doc.undo()
    assert doc.positions.tobytes() == before.tobytes()
