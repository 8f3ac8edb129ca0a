"""Saving onto odd paths (issue 14, item 10): only regular files are replaced, every name the file
system allows can be saved, and temporary files of killed writers are cleaned up."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import textwrap
import time

import pytest

import sdeform
import sdeform.shapes
from sdeform import MeshError, SessionError, fileio


def small_document() -> sdeform.Document:
    doc = sdeform.Document(sdeform.shapes.block(divisions=(8, 2, 2)), n_frames=16)
    doc.add_handle("polyline", points=[[-1.5, 0, 0], [0, 0, 0], [1.5, 0, 0]])
    return doc


@pytest.fixture(scope="module")
def doc():
    return small_document()


def _temporaries(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


# --------------------------------------------------------------------------- non-regular targets


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")
def test_saving_onto_a_fifo_is_refused_and_leaves_it(tmp_path, doc):
    fifo = tmp_path / "pipe.sdeform"
    os.mkfifo(fifo)
    with pytest.raises(SessionError, match="is a pipe .*refusing to replace it"):
        doc.save(fifo)
    mesh_fifo = tmp_path / "pipe.obj"
    os.mkfifo(mesh_fifo)
    with pytest.raises(MeshError, match="is a pipe"):
        doc.export_mesh(mesh_fifo)
    assert stat.S_ISFIFO(fifo.stat().st_mode) and stat.S_ISFIFO(mesh_fifo.stat().st_mode)
    assert _temporaries(tmp_path) == []


def test_saving_onto_a_character_device_is_refused_and_leaves_it(tmp_path, doc):
    """A device node of /dev/null's numbers in tmp_path (so that a wrong answer breaks nothing), and a
    symlink to it: both refused, the node still a device (saving used to replace it with a file)."""
    null = os.stat("/dev/null")
    device = tmp_path / "null.obj"
    try:
        os.mknod(device, stat.S_IFCHR | 0o666, null.st_rdev)
    except (OSError, AttributeError) as exc:
        pytest.skip(f"cannot make a device node here: {exc}")
    for name in ("pose.sdeform", "pose.ply"):
        (tmp_path / name).symlink_to(device)
    for target in (device, tmp_path / "pose.sdeform"):
        with pytest.raises(SessionError, match="is a character device, not a regular file; refusing"):
            doc.save(target)
    for target in (device, tmp_path / "pose.ply"):
        with pytest.raises(MeshError, match="is a character device, not a regular file; refusing"):
            doc.export_mesh(target)
    assert stat.S_ISCHR(device.stat().st_mode) and device.stat().st_rdev == null.st_rdev
    assert _temporaries(tmp_path) == []


def test_saving_onto_dev_null_is_refused():
    # Refused before anything is written, so this cannot harm /dev/null even as root.
    with pytest.raises(SessionError, match="/dev/null: is a character device"):
        fileio.write_bytes_atomically("/dev/null", b"x", SessionError)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


@pytest.mark.parametrize("path", [None, 3.5, "", "a\0b.sdeform", b"a\0b.sdeform"])
def test_saving_to_what_is_not_a_path_is_a_session_error(doc, path):
    with pytest.raises(SessionError):
        doc.save(path)
    with pytest.raises(MeshError):
        doc.export_mesh(path)


# --------------------------------------------------------------------------- long names


@pytest.mark.parametrize("n_bytes", [200, 238, 239, 240, 250, 255])
def test_every_name_length_the_file_system_allows_can_be_saved(tmp_path, doc, n_bytes):
    """Names of 239-255 bytes could never be saved: the temporary name added 18 bytes."""
    name = "p" * (n_bytes - len(".sdeform")) + ".sdeform"
    assert len(name.encode()) == n_bytes
    doc.save(tmp_path / name)
    assert sdeform.open_session(tmp_path / name).history.index == doc.history.index
    mesh_name = "m" * (n_bytes - 4) + ".obj"
    doc.export_mesh(tmp_path / mesh_name)
    assert sdeform.load_mesh(tmp_path / mesh_name).n_vertices == doc.mesh.n_vertices
    assert _temporaries(tmp_path) == []


def test_a_multibyte_name_of_255_bytes_can_be_saved(tmp_path, doc):
    name = "é" * 123 + "x.sdeform"
    assert len(name.encode()) == 255
    doc.save(tmp_path / name)
    assert (tmp_path / name).stat().st_size > 0


def test_a_name_longer_than_the_file_system_allows_is_a_clear_error(tmp_path, doc):
    with pytest.raises(SessionError, match="256 bytes; file systems allow 255"):
        doc.save(tmp_path / ("p" * 248 + ".sdeform"))


def test_a_temporary_name_is_short_and_keeps_the_suffix():
    for base in ("pose.sdeform", "x" * 251 + ".ply", "a." + "b" * 253):
        name = fileio.temporary_name(base)
        assert len(name.encode()) <= 255 and name.startswith(f".sdeform-{os.getpid()}-")
    assert fileio.temporary_name("x" * 251 + ".ply").endswith(".tmp.ply")


# --------------------------------------------------------------------------- stale temporaries


def test_stale_temporaries_of_dead_writers_are_removed_by_the_next_save(tmp_path, doc):
    dead, alive = _dead_pid(), os.getppid()
    old = time.time() - 2 * fileio.STALE_SECONDS
    files = {
        f".sdeform-{dead}-0badc0de.tmp.sdeform": (old, False),  # dead writer, unchanged for 2 minutes: stale
        f".sdeform-{dead}-00000001.tmp.obj": (time.time(), True),  # dead writer but just changed: kept
        f".sdeform-{alive}-00000002.tmp.sdeform": (old, True),  # live writer: kept
        f".sdeform-{alive}-00000003.tmp": (time.time() - 2 * fileio.ABANDONED_SECONDS, False),  # a day old: stale
        ".pose.sdeform.0123456789ab.tmp.sdeform": (time.time() - 2 * fileio.LEGACY_STALE_SECONDS, False),
        ".other.sdeform.0123456789ab.tmp.sdeform": (time.time(), True),  # legacy name, fresh: kept
        ".my-notes.tmp": (old, True),  # not ours
    }
    for name, (mtime, _) in files.items():
        path = tmp_path / name
        path.write_bytes(b"x" * 1000)
        os.utime(path, (mtime, mtime))
    doc.save(tmp_path / "pose.sdeform")
    assert _temporaries(tmp_path) == sorted(name for name, (_, kept) in files.items() if kept)


def test_a_folder_or_link_named_like_a_temporary_is_never_removed(tmp_path, doc):
    dead = _dead_pid()
    folder = tmp_path / f".sdeform-{dead}-00000000.tmp"
    folder.mkdir()
    link = tmp_path / f".sdeform-{dead}-00000001.tmp"
    link.symlink_to(tmp_path / "elsewhere")
    old = time.time() - 2 * fileio.ABANDONED_SECONDS
    os.utime(folder, (old, old))
    os.utime(link, (old, old), follow_symlinks=False)
    fileio.remove_stale_temporaries(str(tmp_path))
    assert folder.is_dir() and link.is_symlink()


_SAVER = textwrap.dedent("""
    import os, sys, time
    import sdeform, sdeform.shapes
    doc = sdeform.Document(sdeform.shapes.block(divisions=(8, 2, 2)), n_frames=16)
    doc.add_handle("polyline", points=[[-1.5, 0, 0], [0, 0, 0], [1.5, 0, 0]])
    doc.save(sys.argv[1])
    os.fsync = lambda fd: time.sleep(60)  # a slow disk: the kill lands while the temporary file exists
    doc.save(sys.argv[1])
""")


def test_temporaries_left_by_kill_9_during_saves_are_cleaned_up(tmp_path):
    """kill -9 in the middle of saves leaves temporary files (50 kills left 6, 41 MB); the next save
    removes them once they are stale, and the session is whole throughout."""
    target = tmp_path / "pose.sdeform"
    for kill in range(3):
        child = subprocess.Popen([sys.executable, "-c", _SAVER, str(target)])
        deadline = time.monotonic() + 120
        while len(_temporaries(tmp_path)) <= kill and time.monotonic() < deadline and child.poll() is None:
            time.sleep(0.02)
        child.send_signal(signal.SIGKILL)
        child.wait()
    left = _temporaries(tmp_path)
    assert len(left) == 3, left  # one per killed writer, each naming its (now dead) process
    sdeform.open_session(target, deform=False)  # never half a file
    small_document().save(target)
    assert len(_temporaries(tmp_path)) == 3  # changed less than a minute ago: a writer elsewhere may own them
    old = time.time() - 2 * fileio.STALE_SECONDS
    for name in left:
        os.utime(tmp_path / name, (old, old))  # as if a minute had passed
    small_document().save(target)
    assert _temporaries(tmp_path) == []
