"""The rendering API: camera agreement with Camera.project, items, the x-ray overlay, PNG files, layout."""

from __future__ import annotations

import subprocess
import sys
import zlib

import numpy as np
import pytest

import sdeform
from sdeform.shapes import block
from sdeform_apps import pictures as render
from sdeform_apps.pictures import LineItem, MarkerItem, MeshItem, RenderError
from sdeform_apps.pictures.items import marker_mesh, tube_mesh
from sdeform_apps.pictures.layout import text_mask

WHITE = np.array([255, 255, 255], np.uint8)


def _nonwhite(image: np.ndarray) -> np.ndarray:
    return np.any(image != WHITE, axis=2)


def _centroid(mask: np.ndarray) -> np.ndarray:
    """Centroid of a pixel mask in Camera.project's continuous coordinates (pixel i spans [i, i+1))."""
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean() + 0.5, ys.mean() + 0.5])


@pytest.mark.parametrize("eye, target, up, fov, size", [
    ((0.3, 0.8, 5.0), (0.0, 0.0, 0.0), (0, 1, 0), 40.0, (320, 240)),
    ((4.0, -2.0, 1.5), (0.5, 0.2, -0.3), (0, 0, 1), 55.0, (200, 300)),
])
def test_projected_point_lands_on_its_pixel(eye, target, up, fov, size):
    cam = sdeform.Camera.look_at(eye, target, up, fov_y=fov, width=size[0], height=size[1])
    right, cam_up, forward = cam.basis
    depth = np.linalg.norm(np.subtract(target, eye))
    # Points away from the image centre, where a wrong focal length or flipped axis would show.
    for offset in ((0.25, 0.15), (-0.2, -0.3)):
        point = np.asarray(target) + depth * np.tan(np.radians(fov) / 2) * (offset[0] * right + offset[1] * cam_up)
        radius = 0.01 * depth
        image = render.render_meshes([MarkerItem([point], color=(1, 0, 0), radius=radius)], cam)
        assert image.shape == (size[1], size[0], 3) and image.dtype == np.uint8
        mask = _nonwhite(image)
        expected_radius_px = cam.focal * radius / depth
        assert mask.sum() > 0.5 * np.pi * expected_radius_px ** 2
        pixel, _ = cam.project(point)
        assert np.linalg.norm(_centroid(mask) - pixel[0]) < 0.6


def test_view_is_not_mirrored():
    """A marker right of and above the target shows up right of and above the image centre."""
    cam = sdeform.Camera.look_at((0, 0, 5), (0, 0, 0), (0, 1, 0), fov_y=40, width=160, height=120)
    image = render.render_meshes([MarkerItem([(0.6, 0.4, 0.0)], radius=0.1)], cam)
    x, y = _centroid(_nonwhite(image))
    assert x > 80 and y < 60


def test_mesh_fills_its_projected_silhouette():
    mesh = block((2.0, 1.0, 1.0), (8, 4, 4))
    cam = sdeform.Camera.look_at((0, 0, 6), (0, 0, 0), (0, 1, 0), fov_y=35, width=240, height=180)
    image = render.render_meshes([MeshItem(mesh.vertices, mesh.faces)], cam)
    mask = _nonwhite(image)
    corners, _ = cam.project([(-1, -0.5, 0.5), (1, 0.5, 0.5)])  # the front face's corners
    (x0, y1), (x1, y0) = corners
    inside = mask[int(y0) + 2:int(y1) - 2, int(x0) + 2:int(x1) - 2]
    assert inside.all()
    outside = mask.copy()
    outside[int(y0) - 2:int(y1) + 3, int(x0) - 2:int(x1) + 3] = False
    assert not outside.any()
    # Lit shading: the front face is neither black nor flat white, and its colour follows the item colour.
    front = image[int(y0) + 2:int(y1) - 2, int(x0) + 2:int(x1) - 2].reshape(-1, 3).mean(axis=0)
    assert 40 < front.mean() < 250
    reddish = render.render_meshes([MeshItem(mesh.vertices, mesh.faces, color=(0.9, 0.1, 0.1))], cam)
    red_front = reddish[int(y0) + 2:int(y1) - 2, int(x0) + 2:int(x1) - 2].reshape(-1, 3).mean(axis=0)
    assert red_front[0] > 2 * red_front[1] and red_front[0] > 2 * red_front[2]


def test_vertex_colors_are_used():
    mesh = block((2.0, 1.0, 1.0), (16, 4, 4))
    colors = np.where(mesh.vertices[:, :1] < 0, [[0.1, 0.2, 0.9]], [[0.9, 0.8, 0.1]])
    cam = sdeform.Camera.look_at((0, 0, 6), (0, 0, 0), (0, 1, 0), fov_y=35, width=240, height=180)
    image = render.render_meshes([{"vertices": mesh.vertices, "faces": mesh.faces, "colors": colors}], cam)
    (xl, yc), (xr, _) = cam.project([(-0.6, 0, 0.5), (0.6, 0, 0.5)])[0]
    left, right = image[int(yc), int(xl)].astype(int), image[int(yc), int(xr)].astype(int)
    assert left[2] > left[0] + 40  # blue side
    assert right[0] > right[2] + 40 and right[1] > right[2] + 40  # yellow side


def test_vertex_colors_match_a_uniform_color():
    mesh = block((2.0, 1.0, 1.0), (8, 4, 4))
    cam = sdeform.Camera.look_at((1, 1, 6), (0, 0, 0), (0, 1, 0), fov_y=35, width=240, height=180)
    color = (0.62, 0.70, 0.84)
    uniform = render.render_meshes([MeshItem(mesh.vertices, mesh.faces, color=color)], cam)
    per_vertex = render.render_meshes([MeshItem(mesh.vertices, mesh.faces, colors=np.tile(color, (mesh.n_vertices, 1)))],
                                      cam)
    assert _nonwhite(uniform).sum() > 1000
    assert np.abs(uniform.astype(int) - per_vertex).max() <= 3


def test_xray_curve_inside_a_mesh_is_visible_and_hidden_one_is_not():
    mesh = block((2.0, 1.0, 1.0), (8, 4, 4))
    seg = [[(-0.8, 0.0, 0.0), (0.8, 0.0, 0.0)]]
    cam = sdeform.Camera.look_at((0, 0, 6), (0, 0, 0), (0, 1, 0), fov_y=35, width=240, height=180)
    plain = render.render_meshes([MeshItem(mesh.vertices, mesh.faces)], cam)
    xray = render.render_meshes([MeshItem(mesh.vertices, mesh.faces), LineItem(seg, color=(1, 0, 0), radius=0.04)], cam)
    hidden = render.render_meshes([MeshItem(mesh.vertices, mesh.faces), LineItem(seg, radius=0.04, xray=False)], cam)
    (x, y), = cam.project([(0.0, 0.0, 0.0)])[0]
    changed = np.any(np.abs(xray.astype(int) - plain) > 20, axis=2)
    assert changed[int(y) - 1:int(y) + 2, int(x)].all()
    assert changed.sum() < 0.1 * changed.size
    pixel = xray[int(y), int(x)].astype(int)
    assert pixel[0] > pixel[1] + 30
    assert np.abs(hidden.astype(int) - plain).max() <= 2


def test_hidden_parts_blend_the_item_colour_at_the_xray_opacity_and_only_for_xray_items():
    mesh = block((2.0, 1.0, 1.0), (8, 4, 4))
    cam = sdeform.Camera.look_at((0, 0, 6), (0, 0, 0), (0, 1, 0), fov_y=35, width=240, height=180)
    inside_x = LineItem([[(-0.8, 0.3, 0.0), (0.8, 0.3, 0.0)]], color=(1.0, 0.0, 0.0), radius=0.05)
    inside_plain = MarkerItem([(0.0, -0.3, 0.0)], color=(0.0, 1.0, 0.0), radius=0.1, xray=False)
    outside = MarkerItem([(1.5, 0.0, 0.9)], color=(0.0, 0.0, 1.0), radius=0.1, xray=False)
    items = [MeshItem(mesh.vertices, mesh.faces), inside_x, inside_plain, outside]
    plain = render.render_meshes(items[:1], cam).astype(float)
    opacity = 0.4
    image = render.render_meshes(items, cam, xray_opacity=opacity).astype(float)
    (line_px,), _ = cam.project([(0.0, 0.3, 0.0)])
    (ball_px,), _ = cam.project([(0.0, -0.3, 0.0)])
    (out_px,), _ = cam.project([(1.5, 0.0, 0.9)])
    at = lambda im, p: im[int(p[1]), int(p[0])]  # noqa: E731
    assert at(image, line_px) == pytest.approx((1 - opacity) * at(plain, line_px) + opacity * np.array([255, 0, 0]),
                                               abs=1.0)
    assert np.array_equal(at(image, ball_px), at(plain, ball_px))  # not x-ray: hidden, so not drawn
    blue = at(image, out_px)
    assert blue[2] > 60 and blue[0] < 5 and blue[1] < 5  # in front of nothing: shaded, not faded
    with pytest.raises(RenderError, match="xray_opacity"):
        render.render_meshes(items, cam, xray_opacity=1.5)


def test_a_line_in_front_of_the_mesh_is_shaded_not_faded():
    mesh = block((2.0, 1.0, 1.0), (8, 4, 4))
    cam = sdeform.Camera.look_at((0, 0, 6), (0, 0, 0), (0, 1, 0), fov_y=35, width=240, height=180)
    front = LineItem([[(-0.8, 0.0, 0.7), (0.8, 0.0, 0.7)]], color=(1.0, 0.0, 0.0), radius=0.05)
    picture = render.render_picture([MeshItem(mesh.vertices, mesh.faces), front], cam)
    (px,), _ = cam.project([(0.0, 0.0, 0.75)])
    pixel = picture.image[int(px[1]), int(px[0])].astype(int)
    assert pixel[0] > 80 and pixel[1] == 0 and pixel[2] == 0  # pure shaded red: nothing of the clay mixed in
    # The picture's z-buffer is the mesh's alone: the line's own depth does not hide the mesh behind it.
    assert picture.meshes.depth[int(px[1]), int(px[0])] == pytest.approx(6.0 - 0.5, rel=1e-9)
    assert picture.visible([(0.0, 0.0, 0.5), (0.0, 0.0, -0.5)], 1e-3).tolist() == [True, False]


def test_camera_for_frames_the_whole_mesh():
    mesh = block((4.0, 1.0, 1.0), (8, 2, 2))
    for view in ("front", "side", "top", "iso"):
        cam = render.camera_for(mesh.vertices, view, 300, 200)
        px, depth = cam.project(mesh.vertices)
        assert (depth > 0).all()
        assert (px[:, 0] > 0).all() and (px[:, 0] < 300).all() and (px[:, 1] > 0).all() and (px[:, 1] < 200).all()
        # Framed tightly: seen across its length, the 4-long block spans most of the picture.
        extent = px.max(axis=0) - px.min(axis=0)
        if view != "side":
            assert extent.max() > 0.6 * 200
    front = render.camera_for(mesh.vertices, "front", 300, 200)
    assert np.allclose(front.basis[2], (0, 0, -1))
    with pytest.raises(RenderError, match="unknown view"):
        render.camera_for(mesh.vertices, "below")


def _read_png_raw(path):
    """Decode an 8-bit RGB PNG written by save_png, independently of Open3D."""
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, header = 8, b"", None
    while pos < len(data):
        n = int.from_bytes(data[pos:pos + 4], "big")
        tag, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        assert zlib.crc32(tag + body) == int.from_bytes(data[pos + 8 + n:pos + 12 + n], "big")
        if tag == b"IHDR":
            header = body
        elif tag == b"IDAT":
            idat += body
        pos += 12 + n
    w, h = int.from_bytes(header[:4], "big"), int.from_bytes(header[4:8], "big")
    rows = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(h, 1 + 3 * w)
    assert (rows[:, 0] == 0).all()
    return rows[:, 1:].reshape(h, w, 3)


def test_save_png_round_trips(tmp_path):
    image = np.random.default_rng(1).integers(0, 256, size=(37, 53, 3), dtype=np.uint8)
    path = tmp_path / "sub" / "x.png"
    render.save_png(path, image)
    assert np.array_equal(_read_png_raw(path), image)
    assert np.array_equal(render.read_png(path), image)  # and Open3D reads it the same
    with pytest.raises(RenderError, match="uint8"):
        render.save_png(tmp_path / "y.png", image.astype(float))


def test_render_writes_path(tmp_path):
    cam = sdeform.Camera.look_at((0, 0, 5), (0, 0, 0), width=64, height=48)
    image = render.render_meshes([MarkerItem([(0, 0, 0)], radius=0.3)], cam, path=tmp_path / "m.png")
    assert np.array_equal(render.read_png(tmp_path / "m.png"), image)


def test_width_height_override_the_camera_size():
    cam = sdeform.Camera.look_at((0, 0, 5), (0, 0, 0), width=64, height=48)
    image = render.render_meshes([MarkerItem([(0, 0, 0)], radius=0.3)], cam, width=96, height=80)
    assert image.shape == (80, 96, 3)
    assert np.linalg.norm(_centroid(_nonwhite(image)) - (48, 40)) < 0.6


def test_side_by_side_places_images_and_labels():
    a = np.zeros((40, 30, 3), np.uint8)
    b = np.full((50, 20, 3), 200, np.uint8)
    out = render.side_by_side([a, b])
    assert out.shape == (50, 50, 3)
    assert (out[:40, :30] == 0).all() and (out[40:, :30] == 255).all() and (out[:, 30:] == 200).all()
    labelled = render.side_by_side([b, b], labels=["REST", ""], label_scale=2)
    assert (labelled[:, 20:] == 200).all()  # no label, no change
    ink = np.any(labelled[:, :20] != 200, axis=2)
    assert 10 < ink.sum() < 0.5 * ink.size
    assert np.array_equal(text_mask("I", 1)[:, 2], np.ones(7, bool))
    with pytest.raises(RenderError, match="labels"):
        render.side_by_side([a, b], labels=["one"])


def test_bad_items_are_refused():
    cam = sdeform.Camera.look_at((0, 0, 5), (0, 0, 0), width=32, height=32)
    with pytest.raises(RenderError, match="faces"):
        render.render_meshes([MeshItem(np.zeros((3, 3)), [[0, 1, 5]])], cam)
    with pytest.raises(RenderError, match="colors"):
        render.render_meshes([MeshItem(np.eye(3), [[0, 1, 2]], colors=np.ones((2, 3)))], cam)
    with pytest.raises(RenderError, match="keys"):
        render.render_meshes([{"what": 1}], cam)
    with pytest.raises(RenderError, match="segments"):
        render.render_meshes([LineItem(np.zeros((4, 3)))], cam)


def test_tube_and_marker_geometry():
    v, f = tube_mesh([[(0, 0, 0), (0, 0, 2)]], radius=0.1, sides=8)
    assert v.shape == (16, 3) and f.shape == (16, 3)
    assert np.allclose(np.linalg.norm(v[:, :2], axis=1), 0.1)
    assert set(np.round(v[:, 2], 9)) == {0.0, 2.0}
    mv, mf = marker_mesh([(1, 2, 3), (-1, 0, 0)], radius=0.5)
    half = len(mv) // 2
    assert np.allclose(np.linalg.norm(mv[:half] - (1, 2, 3), axis=1), 0.5)
    assert np.allclose(np.linalg.norm(mv[half:] - (-1, 0, 0), axis=1), 0.5)
    assert mf.max() == len(mv) - 1


def test_import_does_not_load_open3d():
    code = "import sys, sdeform_apps.pictures; print('open3d' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_pictures_are_drawn_without_open3d(tmp_path):
    """No picture outside the editor touches Open3D's renderer: meshes, curves, ink lines and figures."""
    code = f"""
import sys
import numpy as np
import sdeform
from sdeform.shapes import block
from sdeform_apps import pictures
from sdeform_apps.pictures import figures, ink, weights
mesh = block((2.0, 1.0, 1.0), (8, 4, 4))
doc = sdeform.Document(mesh)
cid = doc.add_handle("polyline", points=[(-0.8, 0, 0), (0, 0, 0), (0.8, 0, 0)])[0]
cam = pictures.camera_for(mesh.vertices, "iso", 120, 90)
pictures.render_meshes([pictures.MeshItem(mesh.vertices, mesh.faces), pictures.MarkerItem([(0, 0, 0)])], cam,
                       path={str(tmp_path / "a.png")!r})
ink.render_lines(mesh, cam, [np.array([(-1.0, 0.5, 0.5), (1.0, 0.5, 0.5)])])
figures.render_segmentation(mesh, doc.curves[cid], cam)
weights.render_blend_weights(doc, cid, cam)
print('open3d' in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False"
    assert (tmp_path / "a.png").exists()


def test_a_segmentation_picture_draws_a_childs_control_points_where_its_parent_carries_them():
    """render_segmentation with posed positions takes the posed control points (doc.posed_control_points):
    the markers are drawn there, not where the child's own points would be."""
    from sdeform.shapes import t_shape
    from sdeform_apps.pictures import figures
    from sdeform_apps.pictures.items import POINT_COLOR
    from sdeform_test_support import project_point
    mesh = t_shape()
    doc = sdeform.Document(mesh)
    trunk = doc.add_handle("polyline", points=[[-2, 0, 0], [-1, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0]])[0]
    branch = doc.add_handle("polyline", points=[[0, 0.35, 0], [0, 1.0, 0], [0, 1.65, 0], [0, 2.3, 0]])[0]
    doc.link((branch, 0), (trunk, 2))
    c, s = np.cos(np.radians(60)), np.sin(np.radians(60))
    doc.rotate_joint(trunk, 2, np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]))
    posed = doc.posed_control_points(branch)
    own = doc.curves[branch].control_points
    cam = render.camera_for(doc.positions, "front", 240, 240)
    image = figures.render_segmentation(mesh, doc.curves[branch], cam, positions=doc.positions,
                                        control_points=posed).astype(int)
    assert POINT_COLOR[0] > 5 * max(POINT_COLOR[1:3])  # red: drawn through the tube faded, still red
    marker = image[..., 0] - image[..., 1:].max(axis=2) > 25

    def marked(point) -> bool:
        x, y = np.round(project_point(cam, point)).astype(int)
        return bool(marker[max(0, y - 2):y + 3, max(0, x - 2):x + 3].any())

    assert all(marked(p) for p in posed[1:]) and not marked(own[-1])
