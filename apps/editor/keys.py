"""The editor's key bindings: chords, the keymap, and their display text."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Chord:
    """A key with its modifiers, e.g. ``Chord("z", ctrl=True, shift=True)``."""

    key: str
    ctrl: bool = False
    shift: bool = False
    alt: bool = False

    def __str__(self) -> str:
        mods = [name for name, on in (("Ctrl", self.ctrl), ("Shift", self.shift), ("Alt", self.alt)) if on]
        return "+".join(mods + [self.key.upper() if len(self.key) == 1 else self.key.capitalize()])


#: Key bindings: chord -> action name. The window's menus and docs/editor.md list these.
KEYMAP: dict[Chord, str] = {
    Chord("z", ctrl=True): "undo",
    Chord("z", ctrl=True, shift=True): "redo",
    Chord("y", ctrl=True): "redo",
    Chord("o", ctrl=True): "open",
    Chord("s", ctrl=True): "save",
    Chord("s", ctrl=True, shift=True): "save_as",
    Chord("e", ctrl=True): "export",
    Chord("q", ctrl=True): "quit",
    Chord("1"): "mode_camera",
    Chord("2"): "mode_sketch",
    Chord("3"): "mode_edit",
    Chord("4"): "mode_link",
    Chord("k"): "toggle_skeleton",
    Chord("r"): "toggle_roi",
    Chord("delete"): "delete_curve",
    Chord("backspace"): "delete_curve",
    Chord("escape"): "cancel",
    Chord("f"): "frame_selected",
    Chord("period"): "frame_selected",
    Chord("home"): "frame_all",
    # Blender's numpad views. Open3D 0.20 delivers no numpad key events at all (measured
    # under Xvfb: KP_1 .. KP_Decimal never reach the window), and the top-row digits pick
    # modes, so the views sit on Alt+digit, the digit Blender uses (Ctrl: the opposite side).
    Chord("1", alt=True): "view_front",
    Chord("3", alt=True): "view_right",
    Chord("7", alt=True): "view_top",
    Chord("1", ctrl=True, alt=True): "view_back",
    Chord("3", ctrl=True, alt=True): "view_left",
    Chord("7", ctrl=True, alt=True): "view_bottom",
    Chord("5", alt=True): "toggle_ortho",
}


def action_for(chord: Chord) -> str | None:
    """The action bound to ``chord`` (shift is ignored on plain digit and letter keys)."""
    action = KEYMAP.get(chord)
    if action is None and chord.shift and not chord.ctrl:
        action = KEYMAP.get(Chord(chord.key, alt=chord.alt))
    return action


def shortcut_of(action: str) -> str:
    """The first chord bound to ``action`` as text ("Ctrl+Z"), or ""."""
    for chord, name in KEYMAP.items():
        if name == action:
            return str(chord)
    return ""
