"""The File menu's actions: open, save, save as, export, and the unsaved-changes question.

Reading and writing run as jobs on a worker thread (:class:`~.jobs.Jobs`);
the document stays as it was when one fails, and the error is shown.
"""

from __future__ import annotations

import os
from typing import Callable

import open3d.visualization.gui as gui

import sdeform
from sdeform.io import mesh_formats

from .dialogs import Dialogs
from .jobs import Jobs
from .recent import RecentFiles
from .state import MESH_FILTER, SESSION_SUFFIX, EditorState, OpenDocument, load_document
from .trace import Trace

def export_filters(plugin_manager=None) -> list[tuple[str, str]]:
    """(suffix, description) of every format a plugin declares writing: what Export offers."""
    found = {}
    for fmt, _ in mesh_formats(plugin_manager):
        if fmt.write:
            found.setdefault(fmt.suffix.lower(), fmt.description or fmt.suffix[1:].upper())
    return list(found.items())


def suggested_session_path(document: OpenDocument | None) -> str:
    """Where Save As proposes to write: the session file, else the mesh's name with .sdeform beside it."""
    if document is None:
        return ""
    if document.session_path:
        return document.session_path
    if document.source_path:
        return os.path.splitext(document.source_path)[0] + SESSION_SUFFIX
    return os.path.join(os.getcwd(), "untitled" + SESSION_SUFFIX)


class FileActions:
    """Opening, saving and exporting the state's document.

    Parameters
    ----------
    state : the editor state (the document, its controller, ``save_as``).
    dialogs : the window's dialogs.
    jobs : runs reading and writing off the GUI thread.
    trace : records saves.
    show_document : called on the GUI thread with a newly opened document and what ``prepare`` made.
    prepare : ``prepare(doc)`` runs in the opening job after reading (binding, normal features).
    recent : the recent-files list opened and saved files go to (default: the user's config file).
    refresh : redraws the panel, title and status after a save or an export.
    show_status : puts a message (None: the mode's hint) in the status line.
    """

    def __init__(self, state: EditorState, dialogs: Dialogs, jobs: Jobs, trace: Trace,
                 show_document: Callable[[OpenDocument, object], None], refresh: Callable[[], None],
                 show_status: Callable[[str | None], None], prepare: Callable[[sdeform.Document], object] = None,
                 recent: RecentFiles | None = None):
        self.state = state
        self.dialogs = dialogs
        self.jobs = jobs
        self.trace = trace
        self.show_document = show_document
        self.prepare = prepare
        self.recent = recent if recent is not None else RecentFiles()
        self.refresh = refresh
        self.show_status = show_status

    def unless_unsaved(self, proceed: Callable[[], None]) -> None:
        """Run ``proceed`` now, or after Save / Discard if the document has unsaved changes (Cancel: never)."""
        if self.state.dirty:
            self.ask_unsaved(proceed)
        else:
            proceed()

    def ask_unsaved(self, proceed: Callable[[], None]) -> None:
        """Save / Discard / Cancel before an action that would lose unsaved changes."""
        name = self.state.document.display_name
        self.dialogs.ask("Unsaved changes", f"{name} has unsaved changes. Save them first?",
                         [("Save", lambda: self.save(then=proceed)), ("Discard", proceed), ("Cancel", None)])

    def open_dialog(self) -> None:
        def choose():
            document = self.state.document
            here = document.session_path or document.source_path if document is not None else None
            self.dialogs.choose_path(gui.FileDialog.OPEN, "Open mesh or session",
                                     [(f"{MESH_FILTER} {SESSION_SUFFIX}", "Meshes and sessions"),
                                      (SESSION_SUFFIX, "Sessions"), (MESH_FILTER, "Meshes"), ("", "All files")],
                                     self.open_path, initial=here or "", recent=self.recent.paths())

        self.unless_unsaved(choose)

    def open_path(self, path: str) -> None:
        """Open a mesh or session; on failure show why and keep the current document."""
        def done(document, error):
            if error is not None:
                self.dialogs.error(f"Could not open {os.path.basename(path)}", error)
                self.show_status(None)
                return
            document, prepared = document
            self.recent.add(path)
            self.show_document(document, prepared)

        def job():
            document = load_document(path)
            return document, (self.prepare(document.doc) if self.prepare is not None else None)

        self.jobs.run(job, done, what=f"Opening {os.path.basename(path)}")

    def save(self, then: Callable[[], None] | None = None) -> None:
        """Save to the session file (or ``save_as``, or ask where); then run ``then`` if it worked."""
        ctl = self.state.controller
        if ctl is None:
            return
        if "save" not in ctl.features:
            self.dialogs.error("Cannot save", sdeform.SessionError("this version of sdeform cannot save sessions"))
            return
        path = self.state.document.session_path or self.state.save_as
        if path is None:
            self.save_as_dialog(then)
            return
        self.save_to(path, then)

    def save_to(self, path: str, then: Callable[[], None] | None = None) -> None:
        if not path.endswith(SESSION_SUFFIX):
            path += SESSION_SUFFIX
        document, ctl = self.state.document, self.state.controller
        doc = document.doc

        def done(_, error):
            if error is not None:
                self.dialogs.error(f"Could not save {os.path.basename(path)}", error)
                return
            document.session_path = path
            self.recent.add(path)
            ctl.message = f"Saved {path}"
            self.trace("saved", path=path, index=doc.history.index, n_commands=len(doc.history.commands))
            self.refresh()
            if then is not None:
                then()

        self.jobs.run(lambda: doc.save(path), done, what=f"Saving {os.path.basename(path)}")

    def save_as_dialog(self, then: Callable[[], None] | None = None) -> None:
        if self.state.controller is None:
            return
        self.dialogs.choose_path(gui.FileDialog.SAVE, "Save session", [(SESSION_SUFFIX, "sdeform sessions")],
                                 lambda path: self.save_to(path, then), initial=suggested_session_path(self.state.document))

    def export_dialog(self) -> None:
        ctl = self.state.controller
        if ctl is None:
            return

        def export(path):
            doc = ctl.doc

            def done(_, error):
                if error is not None:
                    self.dialogs.error(f"Could not export {os.path.basename(path)}", error)
                else:
                    ctl.message = f"Exported the posed mesh to {path}"
                    self.refresh()

            self.jobs.run(lambda: doc.export_mesh(path), done, what=f"Exporting {os.path.basename(path)}")

        source = self.state.document.session_path or self.state.document.source_path or "posed.ply"
        initial = os.path.splitext(source)[0] + "-posed.ply"
        self.dialogs.choose_path(gui.FileDialog.SAVE, "Export posed mesh", export_filters(), export, initial=initial)
