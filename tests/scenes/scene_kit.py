"""Whole figures posed through the public API, and the measures of issue 13 (shared by the scene tests).

A scene is built the way a user builds one: strokes (pixel polylines over a
camera's view) made into `sketch` and `skeleton` curves, every curve made
before any is posed (as a user links a figure before posing it),
links from each limb's first point to a point of the body, constraints, then
`rotate_joint` turns. The measures compare the posed mesh with the rest mesh.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import sdeform


def rotation(degrees: float, axis) -> np.ndarray:
    """The 3x3 rotation by ``degrees`` about ``axis`` (right hand)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    t = np.radians(degrees)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


def polyline(*corners, n: int = 20) -> np.ndarray:
    """A stroke through pixel corners, ``n`` mouse positions per segment (as a hand would draw it)."""
    return np.concatenate([np.linspace(a, b, n) for a, b in zip(corners[:-1], corners[1:])])


@dataclass(frozen=True)
class Stroke:
    """One curve of a scene: the source, the view it is drawn in, its pixels and control points."""

    source: str  # "sketch" or "skeleton"
    view: str  # a key of the scene's cameras
    pixels: np.ndarray
    n_points: int


@dataclass(frozen=True)
class Turn:
    """``rotate_joint(curve, index, rotation(degrees, axis))``, ``axis`` in the posed figure.

    :func:`inner_side` reads the axis as the bend's axis at rest too: true here, where a curve's
    later turns share the axis of its earlier ones and no parent is turned.
    """

    curve: str
    index: int
    degrees: float
    axis: tuple


@dataclass
class Scene:
    mesh: sdeform.Mesh
    doc: sdeform.Document
    ids: dict
    cameras: dict
    turns: list = field(default_factory=list)

    @property
    def names(self) -> dict:
        return {cid: name for name, cid in self.ids.items()}


def build(mesh, cameras: dict, strokes: dict, links: list, constraints: dict | None = None,
          blends: dict | None = None, turns=()) -> Scene:
    """Sketch every curve, link, constrain, then turn the joints: all through the public API.

    ``constraints`` maps a curve's name to its constraints, each a name or ``(name, parameters)``."""
    doc = sdeform.Document(mesh)
    ids = {}
    for name, s in strokes.items():
        ids[name] = doc.add_handle(s.source, stroke=s.pixels, camera=cameras[s.view], n_points=s.n_points)[0]
    for (child, ci), (parent, pi) in links:
        doc.link((ids[child], ci), (ids[parent], pi))
    for name, entries in (constraints or {}).items():
        for constraint in entries:  # a name, or (name, parameters)
            name_, params = (constraint, {}) if isinstance(constraint, str) else constraint
            doc.set_constraint(ids[name], name_, **params)
    for name, scheme in (blends or {}).items():
        doc.set_blend(ids[name], scheme)
    scene = Scene(mesh, doc, ids, cameras)
    for t in turns:
        doc.rotate_joint(ids[t.curve], t.index, rotation(t.degrees, t.axis))
        scene.turns.append(t)
    return scene


# -- measures ----------------------------------------------------------------

def edge_ratios(rest: np.ndarray, posed: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(f, 3) posed / rest length of each face's three edges."""
    before = np.linalg.norm(rest[faces[:, [1, 2, 0]]] - rest[faces], axis=2)
    after = np.linalg.norm(posed[faces[:, [1, 2, 0]]] - posed[faces], axis=2)
    return after / before


def tube_radius(vertices: np.ndarray, points: np.ndarray) -> float:
    """Median distance of ``vertices`` from the polyline through ``points``."""
    best = np.full(len(vertices), np.inf)
    for a, b in zip(points[:-1], points[1:]):
        ab = b - a
        t = np.clip(((vertices - a) @ ab) / (ab @ ab), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(vertices - (a + t[:, None] * ab), axis=1))
    return float(np.median(best))


def inner_side(scene: Scene, turn: Turn, reach: float = 1.0) -> np.ndarray:
    """(f,) bool: the faces on the inner side of a bent joint, in rest coordinates.

    The joint is the curve's rest control point ``turn.index``, the bone the
    rest segment after it, the tube radius the median distance of the curve's
    ROI from its rest control polygon. A face is on the inner side when its
    centre lies within ``reach`` tube radii of the joint along the bone, within
    2.5 radii of the bone's line, and on the side the bone turned towards
    (where the turn moves the bone's far end).
    """
    mesh, curve = scene.mesh, scene.doc.curves[scene.ids[turn.curve]]
    pts = curve.rest_control_points
    radius = tube_radius(mesh.vertices[curve.region == sdeform.ROI], pts)
    joint, bone = pts[turn.index], pts[turn.index + 1] - pts[turn.index]
    towards = rotation(turn.degrees, turn.axis) @ bone - bone
    b, n = bone / np.linalg.norm(bone), towards / np.linalg.norm(towards)
    d = mesh.vertices[mesh.faces].mean(axis=1) - joint
    along = d @ b
    lateral = np.linalg.norm(d - along[:, None] * b, axis=1)
    return (np.abs(along) <= reach * radius) & (lateral <= 2.5 * radius) & (d @ n > 0)


def intersecting_faces(positions: np.ndarray, faces: np.ndarray, slab_faces: int = 3000) -> np.ndarray:
    """Indices of the faces that intersect another face they share no vertex with.

    Open3D's ``get_self_intersecting_triangles`` also reports neighbours that
    share a vertex or an edge (coplanar neighbours touch along it); those pairs
    are dropped. It tests every pair of triangles, so the faces are sorted by
    their lowest coordinate along the mesh's longest axis and cut into runs of
    ``slab_faces``; each run is tested with every face that starts before the
    run's faces end. Of two faces that meet, the one starting lower is in a
    run, and the other starts before that face ends: every pair is tested.
    """
    import open3d as o3d

    P = np.asarray(positions, dtype=np.float64)
    corners = P[faces]
    axis = int(np.argmax(np.ptp(P, axis=0)))
    low, high = corners[:, :, axis].min(axis=1), corners[:, :, axis].max(axis=1)
    order = np.argsort(low, kind="stable")
    found = []
    for start in range(0, len(order), slab_faces):
        run = order[start:start + slab_faces]
        sub = np.flatnonzero((low >= low[run[0]]) & (low <= high[run].max()))
        used, local = np.unique(faces[sub], return_inverse=True)
        tri = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.ascontiguousarray(P[used])),
                                        o3d.utility.Vector3iVector(local.reshape(-1, 3).astype(np.int32)))
        pairs = np.asarray(tri.get_self_intersecting_triangles())
        if len(pairs):
            a, b = sub[pairs[:, 0]], sub[pairs[:, 1]]
            share = (faces[a][:, :, None] == faces[b][:, None, :]).any(axis=(1, 2))
            found.append(np.concatenate([a[~share], b[~share]]))
    return np.unique(np.concatenate(found)) if found else np.zeros(0, dtype=np.int64)


def rigid_residual(rest: np.ndarray, posed: np.ndarray) -> float:
    """Largest distance of ``posed`` from the best rigid motion of ``rest`` (Kabsch)."""
    a, b = rest - rest.mean(0), posed - posed.mean(0)
    U, _, Wt = np.linalg.svd(a.T @ b)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Wt))])
    R = (U @ D @ Wt).T
    return float(np.linalg.norm(a @ R.T - b, axis=1).max())


def end_frame_motion(doc: sdeform.Document, cid: int, rest: np.ndarray) -> np.ndarray:
    """``rest`` points moved rigidly with the curve's last frame (from rest to its posed frame)."""
    now = doc.frame_field(cid)
    then = doc.deformer.rest_frame_field(cid)
    before = np.stack([then.u[-1], then.v[-1], then.w[-1]], axis=1)
    after = np.stack([now.u[-1], now.v[-1], now.w[-1]], axis=1)
    return (rest - then.positions[-1]) @ (after @ before.T).T + now.positions[-1]


def border_steps(scene: Scene) -> dict:
    """Per child curve (by name): the largest change of its blend weight across an edge from its own
    ROI to its start side, per length of that edge in the child's joint-zone radii.

    The zone's transition alone (a smoothstep over two radii) changes by at most 0.75 per radius;
    a seam where the two sides take different fades shows as a much larger step.
    """
    from sdeform.blending import joint_zone
    from sdeform.skeleton import attachments

    mesh, doc = scene.mesh, scene.doc
    owner = doc.deformer.owners(list(doc.curves.values()))
    E = mesh.edges
    out = {}
    for a in attachments(doc.curves, doc.links):
        if a.child_end != "start":
            continue
        c = doc.curves[a.child]
        w = doc.blend_weights(c.id).astype(np.float64)
        mine = (c.region == sdeform.ROI) & (owner == c.id)
        side = c.region == sdeform.START
        e = E[(mine[E[:, 0]] & side[E[:, 1]]) | (mine[E[:, 1]] & side[E[:, 0]])]
        length = np.linalg.norm(mesh.vertices[e[:, 0]] - mesh.vertices[e[:, 1]], axis=1)
        zone = joint_zone(mesh, c, "start")
        out[scene.names[c.id]] = float((np.abs(w[e[:, 0]] - w[e[:, 1]]) / (length / zone.radius)).max())
    return out
