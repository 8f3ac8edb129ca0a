"""The editor is composed of small objects: no mixins, no state shared through one ``self``.

Read from the source (``ast``), so the rules hold for the Open3D parts too
without opening a window: each class reads only attributes it defines
itself, no class inherits from another editor class, and no module touches
another object's underscore names. The shared state is one explicit
:class:`EditorState`, tested here without a window.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import sdeform
from sdeform.shapes import block
from sdeform_apps.editor.interaction import Controller, Mode, Selection
from sdeform_apps.editor.state import TOOL_SETTINGS, EditorState, OpenDocument, load_document

EDITOR = Path(__file__).resolve().parents[2] / "apps" / "editor"
MODULES = sorted(EDITOR.glob("*.py"))


def _classes():
    for path in MODULES:
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef):
                yield path.name, node


def _defined_names(cls: ast.ClassDef) -> set[str]:
    """Names a class defines: methods, class attributes, dataclass fields and every ``self.x = ...``."""
    names = set()
    for item in cls.body:
        if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)):
            names.add(item.name)
        elif isinstance(item, ast.Assign):
            names.update(t.id for t in item.targets if isinstance(t, ast.Name))
        elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
            names.add(item.target.id)
    for node in ast.walk(cls):
        targets = []
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, (ast.AnnAssign, ast.AugAssign)):
            targets = [node.target]
        for target in targets:
            for t in ast.walk(target):
                if isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name) and t.value.id == "self":
                    names.add(t.attr)
    return names


def test_the_editor_modules_are_found():
    names = {p.name for p in MODULES}
    assert {"window.py", "panel.py", "files.py", "state.py", "parameters.py", "interaction.py"} <= names


def test_no_class_inherits_from_another_editor_class():
    """Parts are composed (held and called), never mixed into one class."""
    editor_classes = {cls.name for _, cls in _classes()}
    mixed = [(module, cls.name, base.id) for module, cls in _classes() for base in cls.bases
             if isinstance(base, ast.Name) and base.id in editor_classes]
    assert not mixed, f"classes built from other editor classes (mixins): {mixed}"
    assert not [cls.name for _, cls in _classes() if cls.name.endswith("Mixin")]


def test_every_class_reads_only_attributes_it_defines():
    """No attribute reaches a class through a ``self`` some other class fills in (the old mixins' way)."""
    borrowed = []
    for module, cls in _classes():
        own = _defined_names(cls)
        for node in ast.walk(cls):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "self"
                    and isinstance(node.ctx, ast.Load) and not node.attr.startswith("__") and node.attr not in own):
                borrowed.append(f"{module}: {cls.name} reads self.{node.attr}")
    assert not borrowed, "\n".join(sorted(set(borrowed)))


def test_no_module_touches_another_objects_underscore_names():
    reached = []
    for path in MODULES:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                    and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))):
                reached.append(f"{path.name}:{node.lineno}: .{node.attr}")
            if isinstance(node, ast.ImportFrom) and node.level > 0:
                reached += [f"{path.name}:{node.lineno}: import {alias.name}" for alias in node.names
                            if alias.name.startswith("_")]
    assert not reached, "\n".join(reached)


def test_the_structure_rules_catch_a_mixin():
    """The rules above fail on the shape the editor had: a mixin reading the window's attributes."""
    source = ("class PanelMixin:\n    def refresh(self):\n        return self.controller.mode\n"
              "class EditorWindow(PanelMixin):\n    def __init__(self):\n        self.controller = None\n")
    classes = [node for node in ast.walk(ast.parse(source)) if isinstance(node, ast.ClassDef)]
    panel, window = classes
    assert "controller" not in _defined_names(panel)
    assert "controller" in _defined_names(window)
    assert window.bases[0].id == panel.name


# -- the shared state -------------------------------------------------------------


def _document():
    return OpenDocument(sdeform.Document(block()), None, None)


def test_state_carries_the_tool_settings_to_the_next_document():
    state = EditorState()
    first = _document()
    ctl = Controller(first.doc)
    state.show(first, ctl)
    ctl.mode, ctl.skeleton, ctl.n_points, ctl.n_frames, ctl.spread, ctl.show_roi = Mode.EDIT, True, 9, 120, 2.5, True
    second = _document()
    fresh = Controller(second.doc)
    assert fresh.mode is not Mode.EDIT and fresh.n_points != 9  # the defaults differ, so the carry-over shows
    state.show(second, fresh)
    assert state.controller is fresh and state.document is second
    assert {name: getattr(fresh, name) for name in TOOL_SETTINGS} == {
        "mode": Mode.EDIT, "skeleton": True, "n_points": 9, "n_frames": 120, "spread": 2.5, "show_roi": True}


def test_state_is_read_by_reference_selection_title_and_dirty_follow_the_controller():
    state = EditorState(save_as="/tmp/unused.sdeform")
    assert state.selection is None and not state.dirty and state.title == "untitled - sdeform editor"
    document = OpenDocument(sdeform.Document(block()), "/data/block.ply", None)
    ctl = Controller(document.doc)
    state.show(document, ctl)
    assert state.title == "block.ply - sdeform editor"
    (cid,) = document.doc.add_handle("polyline", points=[[-1.5, 0.0, 0.0], [0.0, 0.0, 0.0], [1.5, 0.0, 0.0]])
    ctl.select(Selection(cid, 1))
    assert state.selection == Selection(cid, 1)  # the controller's selection, not a copy
    assert state.dirty and state.title == "block.ply* - sdeform editor"
    document.session_path = "/data/pose.sdeform"
    assert state.document.display_name == "pose.sdeform"


def test_load_document_opens_meshes_and_sessions_and_names_bad_files(tmp_path):
    mesh_path = tmp_path / "block.ply"
    sdeform.Document(block()).export_mesh(mesh_path)
    opened = load_document(str(mesh_path))
    assert opened.session_path is None and opened.source_path == str(mesh_path)
    assert opened.doc.mesh.n_vertices == block().n_vertices
    session = tmp_path / "pose.sdeform"
    opened.doc.add_handle("polyline", points=[[-1.5, 0.0, 0.0], [1.5, 0.0, 0.0]])
    opened.doc.save(session)
    again = load_document(str(session))
    assert again.session_path == str(session) and len(again.doc.curves) == 1
    with pytest.raises(sdeform.SdeformError, match="missing"):
        load_document(str(tmp_path / "missing.ply"))
