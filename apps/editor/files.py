"""The editor's files: opening meshes and sessions, saving, exporting, and their dialogs."""

from __future__ import annotations

import os

import open3d.visualization.gui as gui

import sdeform

SESSION_SUFFIX = ".sdeform"
MESH_FILTER = ".ply .obj .off .stl .glb .gltf"


class OpenDocument:
    """The open document with where it lives on disk."""

    def __init__(self, doc: sdeform.Document, source_path: str | None, session_path: str | None):
        self.doc = doc
        self.source_path = source_path  # the mesh or session it was opened from
        self.session_path = session_path  # where Save writes (None: ask)


def load_document(path: str) -> OpenDocument:
    """Open a mesh or a session file as a Document (raises SdeformError)."""
    if path.endswith(SESSION_SUFFIX):
        open_session = getattr(sdeform, "open_session", None)
        if open_session is None:
            raise sdeform.SessionError(f"{path}: this version of sdeform cannot open sessions")
        return OpenDocument(open_session(path), path, path)
    return OpenDocument(sdeform.Document(sdeform.load_mesh(path)), path, None)


class FilesMixin:
    """File menu actions of :class:`~.window.EditorWindow` (needs its window, document, jobs)."""

    def _file_dialog(self, mode, title: str, filters, on_done) -> None:
        dlg = gui.FileDialog(mode, title, self.window.theme)
        for pattern, text in filters:
            dlg.add_filter(pattern, text)
        dlg.set_on_cancel(self.window.close_dialog)

        def done(path):
            self.window.close_dialog()
            on_done(path)

        dlg.set_on_done(done)
        self.window.show_dialog(dlg)

    def open_dialog(self) -> None:
        def choose():
            self._file_dialog(gui.FileDialog.OPEN, "Open mesh or session",
                              [(f"{MESH_FILTER} {SESSION_SUFFIX}", "Meshes and sessions"),
                               (SESSION_SUFFIX, "Sessions"), (MESH_FILTER, "Meshes"), ("", "All files")],
                              self.open_path)

        if self.document is not None and self.document.doc.is_dirty:
            self._ask_unsaved(choose)
        else:
            choose()

    def open_path(self, path: str) -> None:
        """Open a mesh or session; on failure show why and keep the current document."""
        def done(document, error):
            if error is not None:
                self.show_error(f"Could not open {os.path.basename(path)}", error)
                self._set_status(None)
                return
            self.set_document(document)

        self.run_job(lambda: load_document(path), done)

    def save(self, then=None) -> None:
        ctl = self.controller
        if ctl is None:
            return
        if "save" not in ctl.features:
            self.show_error("Cannot save", sdeform.SessionError("this version of sdeform cannot save sessions"))
            return
        path = self.document.session_path or self.save_as_default
        if path is None:
            self.save_as_dialog(then)
            return
        self.save_to(path, then)

    def save_to(self, path: str, then=None) -> None:
        if not path.endswith(SESSION_SUFFIX):
            path += SESSION_SUFFIX
        doc = self.document.doc

        def done(_, error):
            if error is not None:
                self.show_error(f"Could not save {os.path.basename(path)}", error)
                return
            self.document.session_path = path
            self.controller.message = f"Saved {path}"
            self._trace("saved", path=path, index=doc.history.index, n_commands=len(doc.history.commands))
            self._refresh_panel()
            if then is not None:
                then()

        self.run_job(lambda: doc.save(path), done)

    def save_as_dialog(self, then=None) -> None:
        if self.controller is None:
            return
        self._file_dialog(gui.FileDialog.SAVE, "Save session", [(SESSION_SUFFIX, "sdeform sessions")],
                          lambda path: self.save_to(path, then))

    def export_dialog(self) -> None:
        ctl = self.controller
        if ctl is None:
            return

        def export(path):
            doc = ctl.doc

            def done(_, error):
                if error is not None:
                    self.show_error(f"Could not export {os.path.basename(path)}", error)
                else:
                    ctl.message = f"Exported the posed mesh to {path}"
                    self._refresh_panel()

            self.run_job(lambda: doc.export_mesh(path), done)

        self._file_dialog(gui.FileDialog.SAVE, "Export posed mesh",
                          [(".ply", "PLY"), (".obj", "OBJ"), (".off", "OFF"), (".stl", "STL"), (".glb", "glTF binary")],
                          export)

    def show_error(self, title: str, error: BaseException) -> None:
        """Show an error in a dialog; the document stays as it was."""
        message = str(error) if isinstance(error, sdeform.SdeformError) else f"{type(error).__name__}: {error}"
        self._trace("error", title=title, message=message)
        self.window.show_message_box(title, message)

    def _ask_unsaved(self, proceed) -> None:
        """Save / Discard / Cancel before an action that would lose unsaved changes."""
        em = self.window.theme.font_size
        dlg = gui.Dialog("Unsaved changes")
        layout = gui.Vert(em, gui.Margins(em, em, em, em))
        name = os.path.basename(self.document.session_path or self.document.source_path or "untitled")
        layout.add_child(gui.Label(f"{name} has unsaved changes. Save them first?"))
        row = gui.Horiz(int(0.5 * em))
        for text, handler in (("Save", lambda: self.save(then=proceed)), ("Discard", proceed), ("Cancel", None)):
            button = gui.Button(text)

            def clicked(h=handler):
                self.window.close_dialog()
                if h is not None:
                    h()

            button.set_on_clicked(clicked)
            row.add_child(button)
        layout.add_child(row)
        dlg.add_child(layout)
        self.window.show_dialog(dlg)
