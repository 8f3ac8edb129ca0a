"""Reading and writing files safely: only regular files of bounded size are read, and a failed
write never leaves half a file where a good one was.

docs/reliability.md (section "Files") states the guarantees and the limits.
"""

from __future__ import annotations

import os
import re
import secrets
import stat
import time
from typing import Callable

from .errors import SdeformError

__all__ = ["ABANDONED_SECONDS", "LEGACY_STALE_SECONDS", "MAX_FILE_BYTES", "STALE_SECONDS", "checked_regular_file",
           "file_path", "read_regular_file", "remove_stale_temporaries", "temporary_name", "write_atomically",
           "write_bytes_atomically"]

#: The largest mesh or session file read (2 GiB); a larger one is refused before it is read.
MAX_FILE_BYTES = 1 << 31
#: A temporary file whose writer process is gone is removed once it has not changed for this long;
#: one not changed for a day is removed whatever its name's process id (ids are reused).
STALE_SECONDS = 60.0
ABANDONED_SECONDS = 24 * 3600.0
#: Temporary files of the older naming carry no process id; they are removed after an hour.
LEGACY_STALE_SECONDS = 3600.0

# Our temporary files: ".sdeform-PID-RANDOM.tmp" plus the target's suffix. Short (under 40 bytes
# with a usual suffix), so any name the file system allows can be saved, and recognisable, so a
# temporary left by a killed writer can be found and removed.
_TEMPORARY = re.compile(r"^\.sdeform-(\d{1,10})-[0-9a-f]{8}\.tmp")
# The names of sdeform 0.x before this scheme: ".NAME.RANDOM12.tmp" plus NAME's suffix.
_LEGACY_TEMPORARY = re.compile(r"^\..+\.[0-9a-f]{12}\.tmp")
_NAME_MAX = 255  # bytes of one path component on Linux, macOS and Windows file systems

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISFIFO, "a pipe (FIFO)"), (stat.S_ISSOCK, "a socket"))


# --------------------------------------------------------------------------- reading


def file_path(path, error: type[SdeformError] = SdeformError) -> str:
    """``path`` as a str, or ``error`` if it is not a file path (None, a number, empty, a NUL byte)."""
    try:
        shown = os.fspath(path)
    except TypeError:
        raise error(f"{path!r} is not a file path (give a str or os.PathLike)") from None
    if (b"\0" if isinstance(shown, bytes) else "\0") in shown:
        raise error(f"{shown!r}: a file path cannot contain a NUL byte")
    if not shown:
        raise error("the file path is empty")
    return os.fsdecode(shown)


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def checked_regular_file(path, error: type[SdeformError] = SdeformError, limit: int | None = None,
                         what: str = "file") -> int:
    """Return the size of the regular file at ``path``; ``error`` naming it if it is missing, not a
    regular file (a folder, device, pipe or socket: those never end or block), or larger than ``limit``.

    ``limit`` defaults to :data:`MAX_FILE_BYTES`. For readers that must be
    given a path (Open3D's); :func:`read_regular_file` also reads.
    """
    limit = MAX_FILE_BYTES if limit is None else limit
    shown = file_path(path, error)
    try:
        info = os.stat(shown)
    except FileNotFoundError:
        raise error(f"{shown}: cannot read: no such file") from None
    except (OSError, ValueError) as exc:
        raise error(f"{shown}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    _check_regular(shown, info, error, limit, what)
    return info.st_size


def _check_regular(shown: str, info: os.stat_result, error, limit: int, what: str) -> None:
    if not stat.S_ISREG(info.st_mode):
        raise error(f"{shown}: is {_kind(info.st_mode)}, not a {what}; only regular files are read")
    if info.st_size > limit:
        raise error(f"{shown}: the file has {info.st_size:,} bytes, more than the {limit:,} a {what} may have")


def read_regular_file(path, error: type[SdeformError] = SdeformError, limit: int | None = None,
                      what: str = "file") -> bytes:
    """Return the bytes of the regular file at ``path``, refused as in :func:`checked_regular_file`.

    The file is opened without blocking (a pipe put in its place between the
    check and the open cannot hang the reader) and checked again on the open
    descriptor, so what is read is the file that was checked; a file that
    grows while it is read is refused rather than read in part.
    """
    limit = MAX_FILE_BYTES if limit is None else limit
    size = checked_regular_file(path, error, limit, what)
    shown = file_path(path, error)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(shown, flags)
    except OSError as exc:
        raise error(f"{shown}: cannot read: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        _check_regular(shown, info, error, limit, what)
        size = info.st_size
        with os.fdopen(fd, "rb", closefd=False) as stream:
            data = stream.read(size + 1)
    except OSError as exc:
        raise error(f"{shown}: cannot read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if len(data) != size:
        raise error(f"{shown}: the file changed size while it was read ({size:,} bytes, then {len(data):,}); "
                    "try again once it is complete")
    return data


# --------------------------------------------------------------------------- writing


def write_atomically(path, write: Callable[[str], None], error: type[SdeformError] = SdeformError) -> None:
    """Run ``write(tmp)`` on a new file beside ``path``, make it durable, then rename it over ``path``.

    ``write`` gets the temporary file's path, which ends in ``path``'s
    suffix (writers that choose the format by suffix still work). A symlink
    at ``path`` is kept: its target is replaced. The old file keeps its
    permissions for the new one. Only a regular file is replaced: a folder,
    device, pipe or socket at ``path`` (or at a symlink's target) is refused.
    Stale temporary files of killed writers in the folder are removed first
    (:func:`remove_stale_temporaries`). On any failure the temporary file is
    removed and the old file is left byte-identical; an ``OSError`` becomes
    ``error`` naming ``path``, anything else propagates as it is.
    """
    shown = file_path(path, error)
    target = os.path.realpath(shown)
    folder, base = os.path.split(target)
    if not base:
        raise error(f"{shown}: is a folder, not a file")
    if len(os.fsencode(base)) > _NAME_MAX:
        raise error(f"{shown}: the file name has {len(os.fsencode(base))} bytes; file systems allow {_NAME_MAX}")
    try:
        info = os.stat(target)
    except FileNotFoundError:
        info = None
    except OSError as exc:
        raise error(f"{shown}: cannot write: {exc.strerror or exc}") from None
    if info is not None and not stat.S_ISREG(info.st_mode):
        raise error(f"{shown}: is {_kind(info.st_mode)}, not a regular file; refusing to replace it")
    if not os.path.isdir(folder):
        raise error(f"{shown}: cannot write, folder {folder} does not exist")
    remove_stale_temporaries(folder)
    tmp = os.path.join(folder, temporary_name(base))
    mode = stat.S_IMODE(info.st_mode) if info is not None else None
    try:
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o666))  # umask applies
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


def temporary_name(base: str) -> str:
    """A new temporary file name for writing ``base``: ``.sdeform-PID-RANDOM.tmp`` and ``base``'s suffix.

    The suffix is left out when it would make the name too long for the file
    system (no writer chooses its format by so long a suffix).
    """
    name = f".sdeform-{os.getpid()}-{secrets.token_hex(4)}.tmp"
    suffix = os.path.splitext(base)[1]
    return name + suffix if len(os.fsencode(name + suffix)) <= _NAME_MAX else name


def remove_stale_temporaries(folder: str, now: float | None = None) -> list[str]:
    """Remove the temporary files that killed writers left in ``folder``; return their names.

    A file named like :func:`temporary_name` is stale when no process with its
    id is running and it has not changed for ``STALE_SECONDS``, or when it has
    not changed for ``ABANDONED_SECONDS`` (process ids are reused). A file of
    the older naming (``.NAME.RANDOM.tmp...``), which names no process, is
    stale after ``LEGACY_STALE_SECONDS``. Only regular files are removed; any error (a file another user owns, a
    folder that cannot be listed) leaves the file where it is.
    """
    now = time.time() if now is None else now
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        ours = _TEMPORARY.match(entry.name)
        if ours is None and not _LEGACY_TEMPORARY.match(entry.name):
            continue
        try:
            info = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        if not stat.S_ISREG(info.st_mode):
            continue
        age = now - info.st_mtime
        if ours is not None:
            stale = age > ABANDONED_SECONDS or (age > STALE_SECONDS and not _process_alive(int(ours.group(1))))
        else:
            stale = age > LEGACY_STALE_SECONDS
        if stale:
            try:
                os.unlink(entry.path)
            except OSError:
                continue
            removed.append(entry.name)
    return removed



def _process_alive(pid: int) -> bool:
    """Whether a process with id ``pid`` runs on this machine (a pid we may not signal counts as running)."""
    if pid <= 0:
        return False
    if pid == os.getpid() or os.name == "nt":  # Windows' os.kill terminates the process: rely on the age
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError, OverflowError):
        return True
    return True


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
