"""Issue 18: the thesis' figure scenarios on the shared models (scenes in thesis_scenes.py).

Figures measured when this was written are in the comments (stanford-bunny.obj: 35,947 vertices;
horse.ply: 48,485; armadillo.obj: 43,243; R the bounding radius).
"""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from thesis_scenes import BUNNY, arm_bend, bone_residuals, bunny_ear, detail_change, horse_leg, tip_turn_and_growth

pytestmark = pytest.mark.models
pytest.importorskip("open3d")

LEGS = ("fore_right", "fore_left", "hind_right", "hind_left")


@pytest.fixture(scope="module")
def bunny():
    from sdeform_test_support import model_path

    return sdeform.load_mesh(model_path(BUNNY))


@pytest.fixture(scope="module")
def horse():
    from sdeform_test_support import model_path

    return sdeform.load_mesh(model_path("horse.ply"))


def test_the_bunny_ear_twists_by_the_angle_and_grows_by_the_factor(bunny):
    """Figure 5.7: the ear's curve twisted 90 degrees and scaled 1.5x at its tip. The tip (348
    vertices beyond the last frame) turns by 90.000 degrees and grows by 1.5000 (spread over all
    of them: 1e-9), its offsets along the curve keep (4e-8 R): the cross-section alone changes."""
    doc, cid = bunny_ear(bunny)
    angle, growth, along = tip_turn_and_growth(doc, cid)
    assert angle.size > 100
    assert np.abs(np.abs(angle) - 90.0).max() < 1.0
    assert np.abs(growth - 1.5).max() < 0.02 * 1.5
    assert np.abs(along).max() < 1e-6 * bunny.radius
    head = doc.curves[cid].region == sdeform.START
    assert head.sum() > 0.9 * bunny.n_vertices  # the head and body are the start side
    assert np.abs(doc.positions[head] - bunny.vertices[head]).max() < 1e-6 * bunny.radius


def test_the_bunny_ear_twist_follows_its_sign_and_undo_restores_the_ear(bunny):
    turned, _, _ = tip_turn_and_growth(*bunny_ear(bunny))
    doc, cid = bunny_ear(bunny, twist_degrees=-40.0, scale=0.8)
    angle, growth, _ = tip_turn_and_growth(doc, cid)
    # the opposite twist turns the other way: -40 where +90 turned by +90 (the sign of the measure is fixed)
    expected = -40.0 * np.sign(np.median(turned))
    assert np.abs(angle - expected).max() < 1.0 and np.abs(growth - 0.8).max() < 0.02 * 0.8
    doc.undo()
    doc.undo()
    assert np.array_equal(doc.positions, bunny.vertices)


@pytest.mark.parametrize("leg", LEGS)
@pytest.mark.parametrize("knee", [-45.0, 45.0])
def test_a_horse_leg_with_rigid_segments_bends_only_at_the_knee(horse, leg, knee):
    """Figure 7.4 (there on a cylinder): each bone keeps its shape (rigid residual under 1% of its
    length: 0.16-0.77% measured at 45 degrees), the rest of the horse is still (exactly)."""
    doc, cid = horse_leg(horse, leg, knee)
    residuals = bone_residuals(doc, cid)
    assert max(residuals) < 0.01, residuals
    body = doc.curves[cid].region == sdeform.START
    assert np.abs(doc.positions[body] - horse.vertices[body]).max() < 1e-9 * horse.radius


def test_rigid_segments_keep_the_bones_straighter_than_the_plain_curve(horse):
    """Without the constraint the same bend bends the bones (2.8-6.3% of their length at 60 degrees,
    against 0.4-1.1% with it)."""
    rigid = bone_residuals(*horse_leg(horse, "hind_left", 60.0, rigid=True))
    plain = bone_residuals(*horse_leg(horse, "hind_left", 60.0, rigid=False))
    assert all(r < 0.5 * p for r, p in zip(rigid, plain)), (rigid, plain)


@pytest.fixture(scope="module")
def armadillo():
    from sdeform_test_support import model_path

    return sdeform.load_mesh(model_path("armadillo.obj"))


def test_a_90_degree_elbow_keeps_the_armadillos_surface_detail(armadillo):
    """Section 7.6: the detail's height over the smoothed surface, the smoothed surface bent by the
    same curve (docs/math.md, Feature preservation), changes by 6.05% RMS over the arm's ROI (3,699
    vertices) without the inner side of the elbow (848), where the slabs' planes cross (thesis 5.5);
    with it, 38%. Figure 5.5's 12 frames give 17%: the measure sees steps."""
    scene, turn = arm_bend(armadillo, 90.0)
    assert detail_change(scene, turn) < 0.10
    assert detail_change(scene, turn, n_frames=12) > 0.10
    scene.doc.undo()
    assert scene.doc.positions.tobytes() == armadillo.vertices.tobytes()
