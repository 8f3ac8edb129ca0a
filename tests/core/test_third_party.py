"""A third-party plugin end to end: installed with pip, discovered, used, saved, reopened, uninstalled.

``tests/sample_plugin`` is its own distribution. It is installed with pip
into a temporary folder (a separate site directory, so the shared test venv
is never modified); "installed" means that folder is on ``sys.path`` (or
``PYTHONPATH`` for a subprocess), "uninstalled" means it is not.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

import sdeform
import sdeform.shapes
from sdeform import session
from sdeform.errors import CommandError, SessionError

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "tests" / "sample_plugin"


@pytest.fixture(scope="session")
def sample_site(tmp_path_factory) -> Path:
    """A folder holding the pip-installed sample plugin (package and .dist-info)."""
    site = tmp_path_factory.mktemp("sample-plugin-site")
    base = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-compile", "--target", str(site)]
    errors = []
    # Offline first (the venv's own setuptools, if it has wheel), then with an isolated build.
    for extra in (["--no-build-isolation"], []):
        result = subprocess.run(base + extra + [str(SAMPLE)], capture_output=True, text=True, cwd=site)
        if result.returncode == 0:
            break
        errors.append(result.stderr[-2000:])
    else:
        pytest.fail("pip could not install tests/sample_plugin:\n" + "\n".join(errors))
    assert list(site.glob("sdeform_sample_plugin-0.3.0.dist-info")), sorted(p.name for p in site.iterdir())
    return site


@pytest.fixture
def installed(sample_site, monkeypatch):
    """The sample plugin installed (its site folder on sys.path) for one test."""
    monkeypatch.syspath_prepend(str(sample_site))
    importlib.invalidate_caches()
    yield sample_site
    monkeypatch.undo()
    importlib.invalidate_caches()


def _sample_entry_points():
    return [ep for ep in metadata.entry_points(group="sdeform") if ep.name == "sample"]


def _posed(doc):
    cid, = doc.add_handle("sample-axis", axis="x", start=0.3, end=0.7, n_points=4)
    doc.set_blend(cid, "sample-linear", radius=0.3)
    doc.set_constraint(cid, "sample-leash", reach=2.0)
    from sdeform_sample_plugin import offset_curve

    offset_curve(doc, cid, (0.0, 0.2, -0.1))
    doc.move_control_points(cid, {3: doc.curves[cid].control_points[3] + (0.0, 0.3, 0.0)}, drag="tip")
    return cid


def test_without_installing_the_plugin_is_absent():
    assert _sample_entry_points() == []
    assert "sample-axis" not in sdeform.Document(sdeform.shapes.block()).components.handle_sources


def test_the_installed_plugin_is_discovered_through_its_entry_point(installed):
    eps = _sample_entry_points()
    assert len(eps) == 1 and eps[0].value == "sdeform_sample_plugin"
    assert eps[0].dist.metadata["Name"] == "sdeform-sample-plugin" and eps[0].dist.version == "0.3.0"
    pm = sdeform.default_plugin_manager()
    assert pm.get_plugin("sample") is not None
    rows = {(kind, name): (plugin, version) for kind, name, plugin, version in
            sdeform.Document(sdeform.shapes.block()).components.describe()}
    assert rows[("handle source", "sample-axis")] == ("sample", "1.2")
    assert rows[("blend scheme", "sample-linear")] == ("sample", "1.2")
    assert rows[("constraint", "sample-leash")] == ("sample", "1.2")
    assert rows[("command", "sample-offset")] == ("sample", "1.2")


def test_the_plugin_uses_only_public_names():
    """Nothing the sample plugin touches of sdeform starts with an underscore."""
    import ast

    tree = ast.parse((SAMPLE / "sdeform_sample_plugin" / "__init__.py").read_text())
    private = [ast.unparse(n) for n in ast.walk(tree) if isinstance(n, ast.Attribute) and n.attr.startswith("_")
               and not n.attr.startswith("__")]
    private += [a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names
                if a.name.startswith("_")]
    assert not private, private


def test_the_plugins_constraint_refuses_an_edit_and_leaves_the_document(installed):
    mesh = sdeform.shapes.block()
    doc = sdeform.Document(mesh)
    cid, = doc.add_handle("sample-axis", axis="x", start=0.25, end=0.75, n_points=4)
    doc.set_constraint(cid, "sample-leash", reach=0.5)
    assert doc.curves[cid].constraints == (("sample-leash", (("reach", 0.5),)),)
    points = doc.curves[cid].control_points
    assert doc.move_control_points(cid, {3: points[3] + (0.0, 0.3, 0.0)})  # within reach
    before, steps = doc.positions.copy(), len(doc.history.commands)
    with pytest.raises(sdeform.ConstraintViolation, match="sample-leash"):
        doc.move_control_points(cid, {3: points[3] + (0.0, 5.0, 0.0)})  # 5 units: far beyond half a length
    assert doc.positions.tobytes() == before.tobytes() and len(doc.history.commands) == steps
    with pytest.raises(CommandError, match="reach must be a positive number"):
        doc.set_constraint(cid, "sample-leash", reach=0)


def test_the_plugins_components_work_in_a_document(installed):
    mesh = sdeform.shapes.block()
    doc = sdeform.Document(mesh)
    cid, = doc.add_handle("sample-axis", axis="x", start=0.25, end=0.75, n_points=4)
    curve = doc.curves[cid]
    x = mesh.vertices[:, 0]
    assert np.array_equal(curve.roi, np.flatnonzero((x >= -1.0) & (x <= 1.0)))
    assert curve.kind == "skeleton" and curve.n_points == 4 and curve.source == "sample-axis"
    assert np.allclose(curve.control_points[:, 1:], 0.0, atol=1e-12)  # centroids of a centred block
    doc.set_blend(cid, "sample-linear", radius=0.4)
    assert doc.curves[cid].blend == ("sample-linear", (("radius", 0.4),))
    with pytest.raises(CommandError, match="radius must be a positive"):
        doc.set_blend(cid, "sample-linear", radius=-1)
    from sdeform_sample_plugin import offset_curve

    offset = np.array([0.1, -0.2, 0.3])
    assert offset_curve(doc, cid, offset)
    # A translated curve, unlinked, translates the whole mesh with it.
    assert np.allclose(doc.positions, mesh.vertices + offset, atol=1e-12)
    doc.undo()
    assert doc.positions.tobytes() == mesh.vertices.tobytes()


def test_the_plugins_blend_scheme_weights_a_linked_joint(installed):
    mesh = sdeform.shapes.block()
    doc = sdeform.Document(mesh)
    axis, = doc.add_handle("sample-axis", axis="x", start=0.1, end=0.5, n_points=4)
    tip, = doc.add_handle("polyline", points=[[0.4, 0, 0], [1.0, 0, 0], [1.6, 0, 0]])
    doc.link((tip, 0), (axis, 3))
    scheme = doc.components.blend_schemes.get("sample-linear")
    calls = []
    original = scheme.precompute

    def counted(context, **params):
        weights = original(context, **params)
        calls.append((params, weights))
        return weights

    scheme.precompute = counted
    # The child turns about its joint: its blend (against what the parent does there) shapes the joint.
    t = np.radians(40)
    doc.rotate_joint(tip, 0, [[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])
    gaussian = doc.positions.copy()
    doc.set_blend(tip, "sample-linear", radius=0.2)
    doc.set_blend(axis, "sample-linear", radius=0.2)
    linear = doc.positions.copy()
    assert calls and all(p == {"radius": 0.2} for p, _ in calls)
    for _, weights in calls:
        assert weights.shape == (mesh.n_vertices,) and 0 <= weights.min() and weights.max() <= 1
    assert not np.array_equal(linear, gaussian)  # the scheme changes the pose
    doc.undo()
    doc.undo()
    assert doc.positions.tobytes() == gaussian.tobytes()


def test_a_session_using_the_plugin_records_it_and_reopens_exactly(installed, tmp_path):
    doc = sdeform.Document(sdeform.shapes.block())
    _posed(doc)
    doc.save(tmp_path / "sample.sdeform")
    records = {(r["kind"], r["name"]): r for r in session.read_session(tmp_path / "sample.sdeform").components}
    for key in [("handle source", "sample-axis"), ("blend scheme", "sample-linear"), ("constraint", "sample-leash"),
                ("command", "sample-offset")]:
        assert records[key]["plugin"] == "sample" and records[key]["version"] == "1.2"
        assert records[key]["distribution"] == "sdeform-sample-plugin"
        assert records[key]["distribution_version"] == "0.3.0"
    again = sdeform.open_session(tmp_path / "sample.sdeform")
    assert again.positions.tobytes() == doc.positions.tobytes()
    assert [c.name for c in again.history.commands] == ["add-handle", "edit-curve", "edit-curve", "sample-offset",
                                                         "edit-curve"]
    assert again.curves[1].constraints == (("sample-leash", (("reach", 2.0),)),)
    with pytest.raises(sdeform.ConstraintViolation):  # the reopened constraint still holds
        again.move_control_points(1, {3: again.curves[1].control_points[3] + (0.0, 50.0, 0.0)})
    while again.can_undo:
        again.undo()
    assert again.positions.tobytes() == again.mesh.vertices.tobytes()
    while again.can_redo:
        again.redo()
    assert again.positions.tobytes() == doc.positions.tobytes()


def test_uninstalled_the_session_fails_naming_the_plugin(sample_site, tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(sample_site))
    importlib.invalidate_caches()
    doc = sdeform.Document(sdeform.shapes.block())
    _posed(doc)
    doc.save(tmp_path / "sample.sdeform")
    monkeypatch.undo()  # uninstall: the site folder leaves sys.path
    importlib.invalidate_caches()
    assert _sample_entry_points() == []
    with pytest.raises(SessionError) as info:
        sdeform.open_session(tmp_path / "sample.sdeform")
    message = str(info.value)
    assert "plugin 'sample'" in message and "sdeform-sample-plugin 0.3.0" in message
    for name in ("sample-axis", "sample-linear", "sample-leash", "sample-offset"):
        assert f"'{name}'" in message
    assert "sample.sdeform" in message


def _cli(args, site=None):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if site is not None:
        env["PYTHONPATH"] = str(site)
    return subprocess.run([sys.executable, "-m", "sdeform_apps.cli", *args], capture_output=True, text=True,
                          env=env, cwd=REPO)


def test_the_cli_lists_uses_and_misses_the_plugin(sample_site, tmp_path, monkeypatch):
    listed = _cli(["plugins"], sample_site)
    assert listed.returncode == 0, listed.stderr
    assert "sample-axis" in listed.stdout and "sample-offset" in listed.stdout
    assert "sample-axis" not in _cli(["plugins"]).stdout

    monkeypatch.syspath_prepend(str(sample_site))
    importlib.invalidate_caches()
    doc = sdeform.Document(sdeform.shapes.block())
    _posed(doc)
    doc.save(tmp_path / "sample.sdeform")
    monkeypatch.undo()
    importlib.invalidate_caches()

    info = _cli(["info", str(tmp_path / "sample.sdeform")], sample_site)
    assert info.returncode == 0, info.stderr
    assert "sample-offset" in info.stdout and "missing" not in info.stdout
    missing = _cli(["info", str(tmp_path / "sample.sdeform")])
    assert missing.returncode == 0 and "missing" in missing.stdout and "sdeform-sample-plugin" in missing.stdout
    exported = _cli(["export", str(tmp_path / "sample.sdeform"), str(tmp_path / "posed.obj")])
    assert exported.returncode == 1 and "plugin 'sample'" in exported.stderr
    assert not (tmp_path / "posed.obj").exists()
    exported = _cli(["export", str(tmp_path / "sample.sdeform"), str(tmp_path / "posed.obj")], sample_site)
    assert exported.returncode == 0, exported.stderr
    posed = sdeform.load_mesh(tmp_path / "posed.obj")
    assert np.allclose(posed.vertices, doc.positions, atol=1e-12)
