"""Undo history: commands and the stack that applies, merges and reverts them.

Follows Qt's QUndoStack: ``push`` applies; a new command merges only into
the top one, never across the clean (saved) index; a command that changes
nothing is dropped, and one that becomes a no-op after merging is removed
(Qt's "obsolete"); macros undo their children in reverse order.

Like Qt's stack, this one knows no document: it is given a ``run``
callable that applies (``"do"``, ``"redo"``) or reverts (``"undo"``) one
command, and raises if it cannot, in which case nothing is recorded. A
command is a pair of functions from one :class:`~sdeform.state.DocumentState`
to the next, so it holds everything it needs and changes nothing itself.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Any, Callable, ClassVar

from .errors import CommandError
from .state import DocumentState

#: ``run(command, direction)`` applies (direction "do" or "redo") or reverts ("undo") a command.
Runner = Callable[["Command", str], None]


class Command:
    """One undoable change. Subclasses are small: old and new values, no mesh copies.

    ``apply`` and ``revert`` take the document's state and return the new
    one (a :class:`~sdeform.state.DocumentState`, built with its ``with_*``
    methods); they never change what they are given. Class attribute
    ``name`` is the registered name sessions use to find the class again;
    ``to_dict`` / ``from_dict`` (de)serialise the instance.
    """

    name: ClassVar[str] = ""
    label: str = ""

    def apply(self, state: DocumentState) -> DocumentState:
        raise NotImplementedError

    def revert(self, state: DocumentState) -> DocumentState:
        raise NotImplementedError

    def merge_key(self) -> Any:
        """Commands with equal, non-None keys may merge (e.g. one mouse drag)."""
        return None

    def merge(self, other: "Command") -> bool:
        """Absorb ``other`` (already applied) into self; return True if merged."""
        return False

    def is_noop(self) -> bool:
        """True if applying this command would change nothing."""
        return False

    def to_dict(self) -> dict:
        raise NotImplementedError

    @classmethod
    def from_dict(cls, data: dict) -> "Command":
        raise NotImplementedError


class Macro(Command):
    """Several commands undone and redone as one step."""

    name = "macro"

    def __init__(self, label: str, children: list[Command] | None = None):
        self.label = label
        self.children = list(children or [])

    def apply(self, state):
        for child in self.children:
            state = child.apply(state)
        return state

    def revert(self, state):
        for child in reversed(self.children):
            state = child.revert(state)
        return state

    def is_noop(self) -> bool:
        return all(c.is_noop() for c in self.children)

    def to_dict(self) -> dict:
        return {"label": self.label, "children": [{"name": c.name, "data": c.to_dict()} for c in self.children]}

    @classmethod
    def from_dict(cls, data: dict, lookup=None) -> "Macro":
        children = [lookup(c["name"]).from_dict(c["data"]) for c in data["children"]]
        return cls(data["label"], children)


class CommandStack:
    """A history: commands, the current index and the clean index.

    Parameters
    ----------
    run : ``run(command, direction)`` applies (``"do"``, ``"redo"``) or
        reverts (``"undo"``) a command on whatever the history edits; if it
        raises, the history records nothing.
    """

    def __init__(self, run: Runner):
        self._run = run
        self.commands: list[Command] = []
        self.index = 0  # commands[:index] are applied
        self.clean_index: int | None = 0
        self._macro: list[Macro] = []
        #: True while ``run`` reverts what a failed push or grouped edit already applied.
        self.rolling_back = False

    @property
    def in_macro(self) -> bool:
        """True inside a ``with stack.macro(...)`` block (nothing can be undone or saved then)."""
        return bool(self._macro)

    # -- state --------------------------------------------------------------

    @property
    def can_undo(self) -> bool:
        return not self._macro and self.index > 0

    @property
    def can_redo(self) -> bool:
        return not self._macro and self.index < len(self.commands)

    @property
    def undo_label(self) -> str:
        return self.commands[self.index - 1].label if self.can_undo else ""

    @property
    def redo_label(self) -> str:
        return self.commands[self.index].label if self.can_redo else ""

    @property
    def is_clean(self) -> bool:
        return self.clean_index == self.index

    def set_clean(self) -> None:
        self.clean_index = self.index

    # -- changes ------------------------------------------------------------

    def push(self, command: Command) -> bool:
        """Apply ``command`` and record it; return False if it changed nothing."""
        if command.is_noop():
            return False
        self._run(command, "do")
        if self._macro:
            self._macro[-1].children.append(command)
            return True
        commands, index, clean = list(self.commands), self.index, self.clean_index
        try:
            self._record(command)
        except BaseException:  # a plugin command's merge raised: the push happens not at all
            self.commands, self.index, self.clean_index = commands, index, clean
            self._rollback(command)
            raise
        return True

    def _rollback(self, command: Command) -> None:
        """Revert a command that was applied but is not recorded (``run`` sees ``rolling_back``)."""
        self.rolling_back = True
        try:
            self._run(command, "undo")
        finally:
            self.rolling_back = False

    def _record(self, command: Command) -> None:
        del self.commands[self.index:]
        if self.clean_index is not None and self.clean_index > self.index:
            self.clean_index = None  # the saved state can no longer be reached
        top = self.commands[-1] if self.commands and self.index != self.clean_index else None
        key = command.merge_key()
        if top is not None and key is not None and top.merge_key() == key and top.merge(command):
            if top.is_noop():  # obsolete: the merged edits cancel out
                self.commands.pop()
                self.index -= 1
            return
        self.commands.append(command)
        self.index += 1

    def undo(self) -> Command | None:
        if not self.can_undo:
            return None
        command = self.commands[self.index - 1]
        self._run(command, "undo")
        self.index -= 1
        return command

    def redo(self) -> Command | None:
        if not self.can_redo:
            return None
        command = self.commands[self.index]
        self._run(command, "redo")
        self.index += 1
        return command

    @contextmanager
    def macro(self, label: str):
        """Group the commands pushed inside the block into one undo step.

        If the block raises, the children already applied are reverted
        (``run`` undoes them as one macro, so observers see each edit undone)
        and the error propagates: the document is as before the block.
        """
        macro = Macro(label)
        self._macro.append(macro)
        try:
            yield macro
        except BaseException:
            self._macro.pop()
            if macro.children:
                self._rollback(macro)
            raise
        self._macro.pop()
        if macro.children:
            if self._macro:
                self._macro[-1].children.append(macro)
            else:
                self._record(macro)

    def clear(self) -> None:
        self.commands.clear()
        self.index = 0
        self.clean_index = 0

    def reset(self, commands: list[Command], index: int, clean_index: int | None) -> None:
        """Take over a history whose first ``index`` commands are already applied (a reopened session)."""
        if self._macro:
            raise CommandError("cannot replace the history inside a grouped edit (macro)")
        commands = list(commands)
        if not 0 <= index <= len(commands) or not (clean_index is None or 0 <= clean_index <= len(commands)):
            raise CommandError(f"history index {index} or clean index {clean_index} is outside 0..{len(commands)}")
        self.commands, self.index, self.clean_index = commands, int(index), clean_index
