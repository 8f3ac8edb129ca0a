"""Writing files so that a failure never leaves half a file where a good one was."""

from __future__ import annotations

import os
import secrets
import stat
from typing import Callable

from .errors import SdeformError

__all__ = ["write_atomically", "write_bytes_atomically"]


def write_atomically(path, write: Callable[[str], None], error: type[SdeformError] = SdeformError) -> None:
    """Run ``write(tmp)`` on a new file beside ``path``, make it durable, then rename it over ``path``.

    ``write`` gets the temporary file's path, which ends in ``path``'s
    suffix (writers that choose the format by suffix still work). A symlink
    at ``path`` is kept: its target is replaced. The old file keeps its
    permissions for the new one. On any failure the temporary file is
    removed and the old file is left byte-identical; an ``OSError`` becomes
    ``error`` naming ``path``, anything else propagates as it is.
    """
    shown = os.fspath(path)
    target = os.path.realpath(shown)
    folder, base = os.path.split(target)
    if os.path.isdir(target):
        raise error(f"{shown}: is a folder, not a file")
    if not os.path.isdir(folder):
        raise error(f"{shown}: cannot write, folder {folder} does not exist")
    tmp = os.path.join(folder, f".{base}.{secrets.token_hex(6)}.tmp{os.path.splitext(base)[1]}")
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
    except OSError:
        mode = None
    try:
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))  # the umask applies
    except OSError as exc:
        raise error(f"{shown}: cannot write in {folder}: {exc.strerror or exc}") from None
    try:
        if mode is not None:
            os.chmod(tmp, mode)
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)  # the bytes are on disk before the name points at them
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise error(f"{shown}: writing failed, the previous file is untouched: {exc.strerror or exc}") from exc
        raise
    _fsync_folder(folder)


def write_bytes_atomically(path, data: bytes, error: type[SdeformError] = SdeformError) -> None:
    """Write ``data`` to ``path`` with :func:`write_atomically`."""
    def write(tmp: str) -> None:
        with open(tmp, "wb") as stream:
            stream.write(data)

    write_atomically(path, write, error)


def _fsync_folder(folder: str) -> None:
    """Make the rename itself durable where the platform allows it."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
