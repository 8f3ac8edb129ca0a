"""The menubar: File, Edit, Mode, View and Help, each item running a named action.

Open3D menu items have fixed texts, so the menubar is rebuilt when what it
shows changes (the undo and redo labels, the mode, the ROI check mark).
"""

from __future__ import annotations

from typing import Callable

import open3d.visualization.gui as gui

from .interaction import Mode, shortcut_of
from .state import EditorState

MENU_OPEN, MENU_SAVE, MENU_SAVE_AS, MENU_EXPORT, MENU_QUIT = 1, 2, 3, 4, 5
MENU_UNDO, MENU_REDO, MENU_DELETE = 11, 12, 13
MENU_MODES = {21: Mode.CAMERA, 22: Mode.SKETCH, 23: Mode.EDIT, 24: Mode.LINK}
MENU_ROI, MENU_RESET_VIEW, MENU_KEYS = 31, 32, 41
MENU_VIEWS = {33: ("Front", "view_front"), 34: ("Right", "view_right"), 35: ("Top", "view_top"),
              36: ("Orthographic on/off", "toggle_ortho"), 37: ("Frame selected", "frame_selected"),
              38: ("Frame all", "frame_all")}

#: Menu item -> the action it runs (the same names as the keymap's, see keys.py).
MENU_ACTIONS = {MENU_OPEN: "open", MENU_SAVE: "save", MENU_SAVE_AS: "save_as", MENU_EXPORT: "export",
                MENU_QUIT: "quit", MENU_UNDO: "undo", MENU_REDO: "redo", MENU_DELETE: "delete_curve",
                MENU_ROI: "toggle_roi", MENU_RESET_VIEW: "reset_view", MENU_KEYS: "keys",
                **{item: f"mode_{mode.value}" for item, mode in MENU_MODES.items()},
                **{item: action for item, (_, action) in MENU_VIEWS.items()}}


def _label(text: str, action: str) -> str:
    keys = shortcut_of(action)
    return f"{text}    {keys}" if keys else text


class Menus:
    """The application's menubar for one window.

    Parameters
    ----------
    app : the Open3D application (it holds the menubar).
    window : the window whose menu callbacks run the actions.
    state : the editor state the menus show.
    perform : ``perform(action)`` runs a menu item's action.
    """

    def __init__(self, app: gui.Application, window: gui.Window, state: EditorState,
                 perform: Callable[[str], None]):
        self.app = app
        self.window = window
        self.state = state
        self.perform = perform
        self._shown = None

    def _key(self) -> tuple:
        ctl = self.state.controller
        hist = ctl.doc.history if ctl else None
        return (hist.undo_label if hist else "", hist.redo_label if hist else "", ctl.mode if ctl else None,
                ctl.show_roi if ctl else False, self.state.document is not None,
                frozenset(ctl.features) if ctl else frozenset(), ctl is not None and ctl.selection is not None)

    def update(self, force: bool = False) -> None:
        """Rebuild the menubar if what it shows changed (or if ``force``)."""
        key = self._key()
        if not force and key == self._shown:
            return
        self._shown = key
        undo_label, redo_label, mode, show_roi, _, features, has_selection = key
        has_doc = self.state.controller is not None

        file_menu = gui.Menu()
        file_menu.add_item(_label("Open...", "open"), MENU_OPEN)
        file_menu.add_item(_label("Save", "save"), MENU_SAVE)
        file_menu.add_item(_label("Save As...", "save_as"), MENU_SAVE_AS)
        file_menu.add_item(_label("Export posed mesh...", "export"), MENU_EXPORT)
        file_menu.add_separator()
        file_menu.add_item(_label("Quit", "quit"), MENU_QUIT)
        edit_menu = gui.Menu()
        edit_menu.add_item(_label(f"Undo {undo_label}" if undo_label else "Undo", "undo"), MENU_UNDO)
        edit_menu.add_item(_label(f"Redo {redo_label}" if redo_label else "Redo", "redo"), MENU_REDO)
        edit_menu.add_separator()
        edit_menu.add_item(_label("Delete curve", "delete_curve"), MENU_DELETE)
        mode_menu = gui.Menu()
        for item, menu_mode in MENU_MODES.items():
            if menu_mode is Mode.LINK and "link" not in features:
                continue
            mode_menu.add_item(_label(menu_mode.value.capitalize(), f"mode_{menu_mode.value}"), item)
            mode_menu.set_checked(item, mode is menu_mode)
        view_menu = gui.Menu()
        view_menu.add_item(_label("Show regions of interest", "toggle_roi"), MENU_ROI)
        view_menu.set_checked(MENU_ROI, bool(show_roi))
        view_menu.add_item("Reset view", MENU_RESET_VIEW)
        view_menu.add_separator()
        for item, (text, action) in MENU_VIEWS.items():
            view_menu.add_item(_label(text, action), item)
        help_menu = gui.Menu()
        help_menu.add_item("Mouse and keys", MENU_KEYS)
        menu = gui.Menu()
        menu.add_menu("File", file_menu)
        menu.add_menu("Edit", edit_menu)
        menu.add_menu("Mode", mode_menu)
        menu.add_menu("View", view_menu)
        menu.add_menu("Help", help_menu)
        for item in (MENU_SAVE, MENU_SAVE_AS):
            file_menu.set_enabled(item, has_doc and "save" in features)
        file_menu.set_enabled(MENU_EXPORT, has_doc)
        edit_menu.set_enabled(MENU_UNDO, bool(undo_label))
        edit_menu.set_enabled(MENU_REDO, bool(redo_label))
        edit_menu.set_enabled(MENU_DELETE, has_doc and has_selection)
        self.app.menubar = menu
        for item, action in MENU_ACTIONS.items():
            self.window.set_on_menu_item_activated(item, lambda a=action: self.perform(a))
