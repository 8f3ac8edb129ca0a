"""The thesis' figure 1.1 on armadillo.obj: both arms raised, one leg lifted, the head turned.

armadillo.obj stands along +y and faces +z (tests/scenes/test_armadillo_pose.py
checks this on its vertices). Seven curves, each from a stroke over a 500 x
500 view: the body and legs from the front (the strokes of
tests/plugins/test_skeleton_armadillo.py, with a fifth control point on the
legs for the knee); the arms and the head from above (the arms reach forward,
so from the front they point at the viewer, and every stroke across the neck
there also crosses the raised shoulders, which joins the arms to the head's
ROI); the tail from the side. "left" and "right" are the viewer's, as in that
test.
"""

from __future__ import annotations

from scene_kit import Stroke, Turn, build, polyline

MODEL = "armadillo.obj"
SIZE = 500
LIMBS = ("left_arm", "right_arm", "left_leg", "right_leg")
JOINT = 2  # the limbs' control points: 0 shoulder or hip, 2 elbow or knee, 4 wrist or ankle

STROKES = {
    "body": Stroke("skeleton", "front", polyline((250, 295), (250, 165)), 4),
    # the arms reach forward, nearly level: seen from the front they point at the viewer, so they are
    # drawn from above, from the shoulder to the wrist
    "left_arm": Stroke("skeleton", "top", polyline((150, 250), (120, 285), (100, 300), (92, 345)), 5),
    "right_arm": Stroke("skeleton", "top", polyline((348, 255), (380, 298), (400, 330), (404, 390)), 5),
    "left_leg": Stroke("skeleton", "front", polyline((218, 300), (192, 360), (192, 415)), 5),
    "right_leg": Stroke("skeleton", "front", polyline((285, 300), (318, 360), (325, 415)), 5),
    # from above, from the back of the head to the snout: the head between the two planes
    "head": Stroke("sketch", "top", polyline((250, 305), (250, 368)), 4),
    # from the side, from the root of the tail to its tip
    "tail": Stroke("skeleton", "side", polyline((322, 288), (352, 310), (380, 322)), 4),
}

#: the arms hang from the body's third point (the chest), the legs and the tail from its first (the
#: pelvis), the head from its last (the top of the chest)
LINKS = [(("left_arm", 0), ("body", 2)), (("right_arm", 0), ("body", 2)), (("left_leg", 0), ("body", 0)),
         (("right_leg", 0), ("body", 0)), (("tail", 0), ("body", 0)), (("head", 0), ("body", 3))]

X, Y, Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
#: Both arms raised 50 degrees about their shoulders (the hands go up), the forearms 20 more at the elbows;
#: the viewer's left leg lifted forward 50 degrees at the hip, its knee bent 60 degrees (the foot
#: goes back); the head turned 30 degrees to the viewer's left, the tail swung a little.
TURNS = [Turn("left_arm", 0, -50, X), Turn("right_arm", 0, -50, X),
         Turn("left_arm", JOINT, -20, X), Turn("right_arm", JOINT, -20, X),
         Turn("left_leg", 0, -50, X), Turn("left_leg", JOINT, 60, X),
         Turn("head", 0, -30, Y), Turn("tail", 0, 15, Y)]


def cameras(mesh):
    from sdeform_apps.pictures import camera_for

    return {view: camera_for(mesh.vertices, view, SIZE, SIZE) for view in ("front", "side", "top")}


def armadillo_pose(mesh, blend: str = "gaussian", limb_constraints=(), turns=TURNS):
    """The scene: every curve sketched, linked, the limbs constrained if asked, then the pose turned.

    No constraint by default. ``limb_constraints`` holds names or ``(name, parameters)``: self-intersection
    in its default mode "rotate" tears the lifted leg's shin, in mode "fold" it meets issue 13's target
    (tests/scenes/test_armadillo_pose.py, test_intersecting_triangles_are_all_in_the_lifted_leg)."""
    children = [child for (child, _), _ in LINKS]
    return build(mesh, cameras(mesh), STROKES, LINKS,
                 constraints={limb: limb_constraints for limb in LIMBS},
                 blends={c: blend for c in children} if blend != "gaussian" else None, turns=turns)
