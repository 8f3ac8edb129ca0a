"""The editor's dialogs: errors, messages, file choosers with a path field, questions with buttons."""

from __future__ import annotations

import os
from typing import Callable

import open3d.visualization.gui as gui

import sdeform

from .trace import Trace


class Dialogs:
    """Shows modal dialogs on one window, and knows whether one is showing.

    Every dialog is built here (message boxes too, rather than Open3D's
    ``show_message_box``, whose closing the app is not told of), so the window
    can leave the keyboard to a dialog's text field while one is open.

    Parameters
    ----------
    window : the Open3D window the dialogs belong to.
    trace : where errors are also recorded.
    """

    def __init__(self, window: gui.Window, trace: Trace):
        self.window = window
        self.trace = trace
        self.showing: str | None = None  # the title of the dialog on screen, None if none

    def _show(self, title: str, dialog) -> None:
        self.showing = title
        self.trace("dialog", title=title)
        self.window.show_dialog(dialog)

    def close(self) -> None:
        """Close the dialog on screen."""
        self.showing = None
        self.window.close_dialog()

    def error(self, title: str, error: BaseException) -> None:
        """Show an error in a dialog: the library's message for a SdeformError, else the exception."""
        message = str(error) if isinstance(error, sdeform.SdeformError) else f"{type(error).__name__}: {error}"
        self.trace("error", title=title, message=message)
        self.ask(title, message, [("Ok", None)])

    def message(self, title: str, text: str) -> None:
        self.ask(title, text, [("Ok", None)])

    def choose_file(self, mode, title: str, filters: list[tuple[str, str]], on_done: Callable[[str], None]) -> None:
        """Open3D's file browser (``gui.FileDialog.OPEN`` or ``SAVE``); ``on_done(path)`` unless cancelled."""
        dlg = gui.FileDialog(mode, title, self.window.theme)
        for pattern, text in filters:
            dlg.add_filter(pattern, text)
        dlg.set_on_cancel(self.close)

        def done(path):
            self.close()
            on_done(path)

        dlg.set_on_done(done)
        self._show(title, dlg)

    def choose_path(self, mode, title: str, filters: list[tuple[str, str]], on_done: Callable[[str], None],
                    initial: str = "", recent: list[str] = ()) -> None:
        """A path field (typed or pasted, ``~`` expanded), the recent files and Browse...; ``on_done(path)``.

        Clicking a recent file puts it in the field; double-clicking it opens it.
        Browse... shows Open3D's file browser instead.
        """
        em = self.window.theme.font_size
        dlg = gui.Dialog(title)
        layout = gui.Vert(int(0.4 * em), gui.Margins(em, em, em, em))
        layout.add_child(gui.Label(title))
        field = gui.TextEdit()
        field.text_value = initial
        field.placeholder_text = "/path/to/file"
        layout.add_child(field)
        action = "Open" if mode == gui.FileDialog.OPEN else "Save"

        def finish(path: str) -> None:
            path = os.path.expanduser(path.strip())
            if not path:
                return
            self.trace("path_chosen", title=title, path=path)
            self.close()
            on_done(path)

        if recent:
            layout.add_child(gui.Label("Recent files (click: into the field, double-click: " + action.lower() + ")"))
            files = gui.ListView()
            files.set_items(list(recent))
            files.set_max_visible_items(min(len(recent), 8))

            def picked(text, double):
                field.text_value = text
                if double:
                    finish(text)

            files.set_on_selection_changed(picked)
            layout.add_child(files)
        row = gui.Horiz(int(0.5 * em))
        ok = gui.Button(action)
        ok.set_on_clicked(lambda: finish(field.text_value))
        browse = gui.Button("Browse...")
        browse.set_on_clicked(lambda: self.choose_file(mode, title, filters, on_done))
        cancel = gui.Button("Cancel")
        cancel.set_on_clicked(self.close)
        for button in (ok, browse, cancel):
            row.add_child(button)
        layout.add_child(row)
        # A wide invisible line gives the path field room for a long path.
        layout.add_child(gui.Label(" " * 90))
        dlg.add_child(layout)
        self._show(title, dlg)

    def ask(self, title: str, text: str, buttons: list[tuple[str, Callable[[], None] | None]]) -> None:
        """A question with a row of buttons; each closes the dialog, then runs its handler (None: nothing)."""
        em = self.window.theme.font_size
        dlg = gui.Dialog(title)
        layout = gui.Vert(em, gui.Margins(em, em, em, em))
        layout.add_child(gui.Label(text))
        row = gui.Horiz(int(0.5 * em))
        for label, handler in buttons:
            button = gui.Button(label)

            def clicked(h=handler):
                self.close()
                if h is not None:
                    h()

            button.set_on_clicked(clicked)
            row.add_child(button)
        layout.add_child(row)
        dlg.add_child(layout)
        self._show(title, dlg)
