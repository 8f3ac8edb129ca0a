"""Recently opened and saved files, kept in the user's config file. Pure Python (no Open3D).

The list lives in ``$XDG_CONFIG_HOME/sdeform/recent.json`` (``~/.config/sdeform`` when
XDG_CONFIG_HOME is unset), newest first, at most :data:`MAX_RECENT` absolute paths. A
missing, unreadable or malformed file is an empty list (the editor never refuses to
start over its config); writing replaces the file atomically, and a failed write
leaves the old list and only costs the entry.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

MAX_RECENT = 10
FILE_NAME = "recent.json"


def config_dir(environ=None) -> Path:
    """The directory of sdeform's user config: $XDG_CONFIG_HOME/sdeform or ~/.config/sdeform."""
    environ = os.environ if environ is None else environ
    base = environ.get("XDG_CONFIG_HOME") or os.path.join(os.path.expanduser("~"), ".config")
    return Path(base) / "sdeform"


class RecentFiles:
    """The recent-files list in one config file.

    Parameters
    ----------
    path : the JSON file (default: ``config_dir() / "recent.json"``).
    """

    def __init__(self, path: str | os.PathLike | None = None):
        self.path = Path(path) if path is not None else config_dir() / FILE_NAME
        self.problem: str | None = None  # why the last read or write failed (None: it worked)

    def paths(self) -> list[str]:
        """The stored paths, newest first, those that no longer exist left out."""
        return [p for p in self._read() if os.path.exists(p)]

    def add(self, path: str | os.PathLike) -> None:
        """Put ``path`` (made absolute) first; drop its older entry and the oldest beyond MAX_RECENT."""
        path = os.path.abspath(os.fspath(path))
        entries = [path] + [p for p in self._read() if p != path]
        self._write(entries[:MAX_RECENT])

    def _read(self) -> list[str]:
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return []
        except (OSError, ValueError) as exc:
            self.problem = f"{self.path}: {exc}"
            return []
        if not isinstance(data, dict) or not isinstance(data.get("recent"), list):
            self.problem = f"{self.path}: not a recent-files list"
            return []
        return [p for p in data["recent"] if isinstance(p, str)]

    def _write(self, entries: list[str]) -> None:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_name(self.path.name + ".tmp")
            tmp.write_text(json.dumps({"recent": entries}, indent=1), encoding="utf-8")
            os.replace(tmp, self.path)
            self.problem = None
        except OSError as exc:
            self.problem = f"{self.path}: {exc}"
