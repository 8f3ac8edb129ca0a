"""What the editor's parts share: the open document, its controller, where Save writes.

The window, the panel, the file actions and the menus each hold the one
:class:`EditorState` they were built with and read it when they refresh
(Open3D's ``vis_gui.py`` keeps its ``Settings`` apart from the window in the
same way). Nothing here imports Open3D, so opening documents and carrying
the tool settings from one document to the next are tested without a window.
"""

from __future__ import annotations

import os

import sdeform

from .interaction import Controller, Selection, window_title

SESSION_SUFFIX = ".sdeform"
MESH_FILTER = ".ply .obj .off .stl .glb .gltf"

#: Controller settings that belong to the user, not to a document: a newly
#: opened mesh keeps the mode, the new-curve settings and the ROI colouring.
TOOL_SETTINGS = ("mode", "skeleton", "n_points", "n_frames", "spread", "show_roi")


class OpenDocument:
    """The open document with where it lives on disk."""

    def __init__(self, doc: sdeform.Document, source_path: str | None, session_path: str | None):
        self.doc = doc
        self.source_path = source_path  # the mesh or session it was opened from
        self.session_path = session_path  # where Save writes (None: ask)

    @property
    def display_name(self) -> str:
        """The file name the title and the unsaved-changes dialog show ("untitled" if none)."""
        return os.path.basename(self.session_path or self.source_path or "untitled")


def load_document(path: str) -> OpenDocument:
    """Open a mesh or a session file as a Document (raises SdeformError)."""
    if path.endswith(SESSION_SUFFIX):
        open_session = getattr(sdeform, "open_session", None)
        if open_session is None:
            raise sdeform.SessionError(f"{path}: this version of sdeform cannot open sessions")
        return OpenDocument(open_session(path), path, path)
    return OpenDocument(sdeform.Document(sdeform.load_mesh(path)), path, None)


class EditorState:
    """The open document and its controller, shared by reference between the editor's parts.

    Parameters
    ----------
    save_as : where Save writes a document that has no session file yet
        (``--save-as``), instead of asking.
    """

    def __init__(self, save_as: str | None = None):
        self.save_as = save_as
        self.document: OpenDocument | None = None
        self.controller: Controller | None = None

    def show(self, document: OpenDocument, controller: Controller) -> None:
        """Make ``document`` (edited through ``controller``) the current one.

        The tool settings (:data:`TOOL_SETTINGS`) carry over from the previous
        controller, so opening a second mesh keeps the mode and curve settings.
        """
        old = self.controller
        if old is not None:
            for name in TOOL_SETTINGS:
                setattr(controller, name, getattr(old, name))
        self.document = document
        self.controller = controller

    @property
    def selection(self) -> Selection | None:
        """The selected curve and control point (None without a document or a selection)."""
        return None if self.controller is None else self.controller.selection

    @property
    def dirty(self) -> bool:
        """True if the open document has changes that are not saved."""
        return self.document is not None and self.document.doc.is_dirty

    @property
    def title(self) -> str:
        """The window title: the file name with ``*`` while there are unsaved changes."""
        if self.document is None:
            return window_title(None, False)
        return window_title(self.document.session_path or self.document.source_path, self.dirty)
