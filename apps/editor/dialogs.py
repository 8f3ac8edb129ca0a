"""The editor's dialogs: errors, messages, file choosers and questions with buttons."""

from __future__ import annotations

from typing import Callable

import open3d.visualization.gui as gui

import sdeform

from .trace import Trace


class Dialogs:
    """Shows modal dialogs on one window.

    Parameters
    ----------
    window : the Open3D window the dialogs belong to.
    trace : where errors are also recorded.
    """

    def __init__(self, window: gui.Window, trace: Trace):
        self.window = window
        self.trace = trace

    def error(self, title: str, error: BaseException) -> None:
        """Show an error in a dialog: the library's message for a SdeformError, else the exception."""
        message = str(error) if isinstance(error, sdeform.SdeformError) else f"{type(error).__name__}: {error}"
        self.trace("error", title=title, message=message)
        self.window.show_message_box(title, message)

    def message(self, title: str, text: str) -> None:
        self.window.show_message_box(title, text)

    def choose_file(self, mode, title: str, filters: list[tuple[str, str]], on_done: Callable[[str], None]) -> None:
        """An Open3D file dialog (``gui.FileDialog.OPEN`` or ``SAVE``); ``on_done(path)`` unless cancelled."""
        dlg = gui.FileDialog(mode, title, self.window.theme)
        for pattern, text in filters:
            dlg.add_filter(pattern, text)
        dlg.set_on_cancel(self.window.close_dialog)

        def done(path):
            self.window.close_dialog()
            on_done(path)

        dlg.set_on_done(done)
        self.window.show_dialog(dlg)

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
                self.window.close_dialog()
                if h is not None:
                    h()

            button.set_on_clicked(clicked)
            row.add_child(button)
        layout.add_child(row)
        dlg.add_child(layout)
        self.window.show_dialog(dlg)
