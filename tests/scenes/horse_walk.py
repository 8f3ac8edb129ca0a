"""The horse walk of issue 13, sketched on horse.ply: seven curves, every one from a stroke.

horse.ply stands along +z and faces +y (tests/scenes/test_horse_walk.py
checks this on its vertices): the legs are the four columns of vertices at
the lowest z, the head the highest part, at the largest y. So the strokes
are drawn in the two side views, from +x (the horse's right) and from -x
(its left), 600 x 600 pixels, and a walk turns the legs about x, the
horse's left-right axis: a positive angle swings a hoof forward (+y).
"""

from __future__ import annotations

from scene_kit import Stroke, Turn, build, polyline

MODEL = "horse.ply"
SIZE = 600
#: view -> direction from the horse to the eye; up is +z in both.
VIEWS = {"right": (1.0, 0.0, 0.0), "left": (-1.0, 0.0, 0.0)}
LEGS = ("fore_right", "hind_left", "fore_left", "hind_right")
KNEE = 2  # the legs' control points: 0 hip, 2 knee (carpus in front, hock behind), 4 fetlock

STROKES = {
    # along the flank, rump to shoulder: a skeleton curve through the trunk
    "body": Stroke("skeleton", "right", polyline((148, 275), (260, 285), (372, 280)), 6),
    # up the neck from its middle to the poll, drawn on the left, the side the head is turned to
    "neck": Stroke("skeleton", "left", polyline((200, 228), (170, 205), (142, 182)), 5),
    # horse.ply has no tail: this short stroke over the top of the rump, where a tail would
    # leave it, is the nearest thing (a surface curve: the croup is no tube)
    "tail": Stroke("sketch", "right", polyline((160, 250), (145, 225)), 4),
    # each leg from where it leaves the body (the crotch behind, the chest in front) to the fetlock;
    # the near legs of each view
    "hind_right": Stroke("skeleton", "right", polyline((172, 314), (167, 345), (152, 374), (135, 424), (141, 463)), 5),
    "fore_right": Stroke("skeleton", "right", polyline((350, 352), (352, 373), (337, 422), (336, 463)), 5),
    "hind_left": Stroke("skeleton", "left", polyline((452, 314), (466, 342), (480, 369), (497, 416), (494, 453)), 5),
    "fore_left": Stroke("skeleton", "left", polyline((237, 349), (232, 369), (228, 416), (213, 453)), 5),
}

#: (child, its first point) -> (body, the point it hangs from): the hind legs and the tail at the rump
#: end of the body, the fore legs and the neck at its shoulder end.
LINKS = [(("hind_right", 0), ("body", 0)), (("hind_left", 0), ("body", 0)), (("tail", 0), ("body", 0)),
         (("fore_right", 0), ("body", 5)), (("fore_left", 0), ("body", 5)), (("neck", 0), ("body", 5))]

X, Z = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)
#: A walk: the right fore and left hind legs swing forward, lifted and bent; the left fore and
#: right hind legs push back, nearly straight. A carpus flexes with the hoof going back (a
#: negative turn), a hock with the hoof going forward (positive). The neck turns the head a
#: little further to the left, the tail a little up.
WALK = {"fore_right": (35, -75), "hind_left": (20, 25), "fore_left": (-15, -5), "hind_right": (-20, 10)}
TURNS = ([Turn(leg, 0, hip, X) for leg, (hip, _) in WALK.items()]
         + [Turn(leg, KNEE, knee, X) for leg, (_, knee) in WALK.items()]
         + [Turn("neck", 0, 15, Z), Turn("tail", 0, 8, X)])


def cameras(mesh):
    from sdeform_apps.pictures import camera_for

    return {view: camera_for(mesh.vertices, "side", SIZE, SIZE, direction=d, up=Z) for view, d in VIEWS.items()}


def horse_walk(mesh, blend: str = "gaussian", leg_constraints=("self-intersection",), turns=TURNS):
    """The scene: every curve sketched, linked, the legs constrained, then the walk turned."""
    children = [child for (child, _), _ in LINKS]
    return build(mesh, cameras(mesh), STROKES, LINKS,
                 constraints={leg: leg_constraints for leg in LEGS},
                 blends={c: blend for c in children} if blend != "gaussian" else None, turns=turns)
