"""The editor's recent-files list and progress text, without a window."""

from __future__ import annotations

import json

import pytest

from sdeform_apps.editor.jobs import Jobs
from sdeform_apps.editor.recent import MAX_RECENT, RecentFiles, config_dir


def test_config_dir_follows_xdg_config_home():
    assert str(config_dir({"XDG_CONFIG_HOME": "/cfg"})) == "/cfg/sdeform"
    assert str(config_dir({})).endswith("/.config/sdeform")


def test_recent_files_newest_first_unique_capped_and_missing_ones_left_out(tmp_path):
    recent = RecentFiles(tmp_path / "cfg" / "recent.json")
    assert recent.paths() == []
    files = []
    for i in range(MAX_RECENT + 3):
        f = tmp_path / f"m{i}.ply"
        f.write_text("x")
        files.append(str(f))
        recent.add(f)
    recent.add(files[5])  # opened again: moves to the front, not listed twice
    listed = recent.paths()
    assert listed[0] == files[5] and len(listed) == MAX_RECENT and len(set(listed)) == MAX_RECENT
    assert files[0] not in listed  # the oldest dropped
    (tmp_path / "m12.ply").unlink()
    assert files[12] not in recent.paths()
    # Another RecentFiles on the same file (the next editor session) sees the same list.
    assert RecentFiles(tmp_path / "cfg" / "recent.json").paths() == recent.paths()


@pytest.mark.parametrize("content", ["{not json", json.dumps([1, 2]), json.dumps({"recent": "x"})])
def test_a_broken_config_file_is_an_empty_list_and_is_replaced_on_the_next_add(tmp_path, content):
    path = tmp_path / "recent.json"
    path.write_text(content)
    recent = RecentFiles(path)
    assert recent.paths() == [] and str(path) in recent.problem
    f = tmp_path / "a.ply"
    f.write_text("x")
    recent.add(f)
    assert recent.paths() == [str(f)] and recent.problem is None


def test_an_unwritable_config_is_reported_not_raised(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    recent = RecentFiles(blocker / "sub" / "recent.json")  # a parent that is a file
    recent.add(tmp_path / "a.ply")
    assert recent.problem is not None and recent.paths() == []


def test_progress_text_names_the_running_job_and_its_time():
    now = [10.0]
    waiting = []
    jobs = Jobs(call_soon=waiting.append, on_busy=lambda text: None, clock=lambda: now[0])
    assert not jobs.active and jobs.progress_text() is None
    import threading
    gate = threading.Event()
    jobs.run(gate.wait, lambda result, error: None, what="Opening horse.ply")
    now[0] = 11.5
    text = jobs.progress_text()
    assert jobs.active and text.endswith("Opening horse.ply... 1.5 s")
    gate.set()
    for _ in range(200):
        if waiting:
            break
        threading.Event().wait(0.01)
    waiting.pop()()  # the GUI thread runs the result
    assert not jobs.active


def test_export_offers_every_declared_writer():
    """The Export dialog's filters are the formats the plugins declare writing, glTF text included."""
    from sdeform_apps.editor.files import export_filters
    from sdeform_apps.session_cli import export_suffixes

    suffixes = [suffix for suffix, _ in export_filters()]
    assert suffixes == export_suffixes() and ".gltf" in suffixes and ".glb" in suffixes
