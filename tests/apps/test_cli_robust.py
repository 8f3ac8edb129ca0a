"""The ``sdeform`` command line on broken input (issue 14, item 9): never a traceback, one line of
error and a non-zero exit, a broken plugin one line of warning, and nothing from a file reaching the
terminal as an escape sequence."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import textwrap

import msgpack
import numpy as np
import pytest

import sdeform
import sdeform.shapes
from sdeform_apps import cli, session_cli
from sdeform_apps.terminal import printable


def sdeform_cli(*argv, env=None, timeout=300) -> subprocess.CompletedProcess:
    """Run ``python -m sdeform_apps.cli ARGV`` as a user would run ``sdeform ARGV``."""
    return subprocess.run([sys.executable, "-m", "sdeform_apps.cli", *map(str, argv)], capture_output=True,
                          text=True, timeout=timeout, env=env)


def rewritten(data: bytes, edit) -> bytes:
    """The session ``data`` with ``edit(payload)`` applied and its checksum made to match again."""
    outer = msgpack.unpackb(data, raw=False)
    unpacker = msgpack.Unpacker(raw=False, max_buffer_size=len(outer["payload"]) + 1)
    unpacker.feed(outer["payload"])
    blobs, tree = unpacker.unpack(), unpacker.unpack()
    edit(tree)
    packed = msgpack.packb(blobs, use_bin_type=True) + msgpack.packb(tree, use_bin_type=True)
    return msgpack.packb(dict(outer, sha256=hashlib.sha256(packed).digest(), payload=packed), use_bin_type=True)


@pytest.fixture(scope="module")
def session_bytes(tmp_path_factory) -> bytes:
    doc = sdeform.Document(sdeform.shapes.block(divisions=(8, 2, 2)), n_frames=16)
    doc.add_handle("polyline", points=[[-1.5, 0, 0], [0, 0, 0], [1.5, 0, 0]])
    path = tmp_path_factory.mktemp("cli") / "pose.sdeform"
    doc.save(path)
    return path.read_bytes()


def _assert_one_line_error(status: int, err: str) -> None:
    assert status == 1, err
    assert "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith("sdeform: "), err


# --------------------------------------------------------------------------- info on damaged files


@pytest.mark.parametrize("links", [[5], [[1, 0]], ["a"], 7, [[1, 0, 2, "x"]]])
def test_info_on_malformed_links_is_one_line_not_a_traceback(tmp_path, session_bytes, capsys, links):
    path = tmp_path / "links.sdeform"

    def edit(tree):
        tree["state"]["links"] = links

    path.write_bytes(rewritten(session_bytes, edit))
    status = cli.main(["info", str(path)])
    _assert_one_line_error(status, capsys.readouterr().err)


def test_info_on_a_malformed_curve_is_one_line(tmp_path, session_bytes, capsys):
    path = tmp_path / "curve.sdeform"

    def edit(tree):
        tree["state"]["curves"][0]["control_points"] = "not an array"

    path.write_bytes(rewritten(session_bytes, edit))
    status = cli.main(["info", str(path)])
    _assert_one_line_error(status, capsys.readouterr().err)


def test_info_prints_names_from_the_file_escaped(tmp_path, session_bytes, capsys):
    hostile = "block\x1b]0;owned\x07\x1b[2J\u202eevil\nline"

    def edit(tree):
        tree["mesh"]["name"] = hostile
        tree["writer"]["name"] = "sdeform\x1b[31m"
        tree["writer"]["version"] = "\x9b1m"  # a C1 control: CSI on some terminals

    path = tmp_path / "names.sdeform"
    path.write_bytes(rewritten(session_bytes, edit))
    assert cli.main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert not any(c in out for c in "\x1b\x07\x9b\u202e"), out
    assert r"block\x1b]0;owned\x07\x1b[2J\u202eevil\nline" in out and r"sdeform\x1b[31m" in out


def test_printable_escapes_controls_and_cuts_long_text():
    assert printable("plain name 1.0") == "plain name 1.0"
    assert printable("é ü 日本") == "é ü 日本"
    assert printable("a\x1bb\x00c\u200bd\U000e0001") == r"a\x1bb\x00c\u200bd\U000e0001"
    cut = printable("x" * 10_000)
    assert len(cut) < 300 and "9,800 more characters" in cut


# --------------------------------------------------------------------------- errors


def test_an_unexpected_error_is_one_line_without_traceback(tmp_path, session_bytes, capsys, monkeypatch):
    def broken(path):
        raise TypeError("boom\nsecond line")

    monkeypatch.setattr(session_cli, "read_session", broken)
    status = cli.main(["info", "whatever.sdeform"])
    err = capsys.readouterr().err
    _assert_one_line_error(status, err)
    assert "internal error: TypeError: boom\\nsecond line" in err


def test_an_interrupt_is_one_line_and_status_130(monkeypatch, capsys):
    def interrupted(path):
        raise KeyboardInterrupt

    monkeypatch.setattr(session_cli, "read_session", interrupted)
    assert cli.main(["info", "x.sdeform"]) == 130
    assert capsys.readouterr().err == "sdeform: interrupted\n"


def test_an_error_message_with_escapes_from_a_file_name_is_escaped(tmp_path, capsys):
    status = cli.main(["info", str(tmp_path / "no\x1b[2Jsuch.sdeform")])
    err = capsys.readouterr().err
    _assert_one_line_error(status, err)
    assert "\x1b" not in err and r"\x1b[2J" in err


def _crashing_ply(path) -> None:
    head = ("ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
            "property float z\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n").encode()
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], "<f4").tobytes()
    faces = b"".join(b"\x03" + np.array(f, "<i4").tobytes() for f in [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 9**9]])
    path.write_bytes(head + vertices + faces)


def test_demo_on_a_ply_indexing_past_its_vertices_is_an_error_not_a_crash(tmp_path):
    path = tmp_path / "past.ply"
    _crashing_ply(path)  # Open3D's reader died of SIGSEGV on it: exit status -11, no message
    run = sdeform_cli("demo", "--mesh", path, "--out", tmp_path / "out")
    lines = [line for line in run.stderr.splitlines() if line]
    assert run.returncode == 1 and "Traceback" not in run.stderr
    assert lines == [f"sdeform: error: {path}: face 3 has vertex index {9**9}, out of range [0, 4) (1 such corners)"]


@pytest.mark.parametrize("target", ["/dev/zero", "fifo"])
def test_demo_and_info_refuse_devices_and_pipes_at_once(tmp_path, target):
    if target == "fifo":
        target = tmp_path / "pipe.ply"
        os.mkfifo(target)
    for argv in (["demo", "--mesh", target, "--out", tmp_path / "out"], ["info", target]):
        run = sdeform_cli(*argv, timeout=120)
        _assert_one_line_error(run.returncode, run.stderr)
        assert "only regular files are read" in run.stderr, run.stderr


# --------------------------------------------------------------------------- broken plugins


def _installed_plugin(folder, name: str, module: str, source: str) -> None:
    """A distribution with an ``sdeform`` entry point, found through PYTHONPATH."""
    info = folder / f"{name}-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(f"[sdeform]\n{name} = {module}\n")
    (folder / f"{module}.py").write_text(textwrap.dedent(source))


@pytest.fixture(scope="module")
def broken_plugins_env(tmp_path_factory):
    folder = tmp_path_factory.mktemp("site")
    _installed_plugin(folder, "broken_import", "broken_import_mod",
                      'raise ImportError("needs libfoo\\x1b[31m\\nand more")\n')
    _installed_plugin(folder, "broken_verbs", "broken_verbs_mod", """
        import sdeform

        @sdeform.hookimpl
        def sdeform_cli_subcommands(subparsers):
            raise RuntimeError("cannot add verbs")
        """)
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(folder), os.environ.get("PYTHONPATH", "")]))


@pytest.mark.parametrize("argv", [["--version"], ["plugins"], ["--help"]])
def test_a_plugin_that_fails_to_import_is_one_warning_and_every_verb_works(broken_plugins_env, argv):
    run = sdeform_cli(*argv, env=broken_plugins_env)
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    warnings = run.stderr.splitlines()
    assert len(warnings) == 2, warnings  # one line per broken plugin
    assert any("broken_import" in w and "failed to load: ImportError: needs libfoo" in w for w in warnings)
    assert any("broken_verbs" in w and "failed to add its verbs" in w for w in warnings)
    assert "\x1b" not in run.stderr
    if argv == ["--version"]:
        assert run.stdout.strip() == f"sdeform {sdeform.__version__}"
    if argv == ["plugins"]:
        assert "polyline" in run.stdout


def test_with_a_broken_plugin_sessions_still_open_and_export(broken_plugins_env, tmp_path, session_bytes):
    path = tmp_path / "pose.sdeform"
    path.write_bytes(session_bytes)
    run = sdeform_cli("export", path, tmp_path / "pose.obj", env=broken_plugins_env)
    assert run.returncode == 0, run.stderr
    assert sdeform.load_mesh(tmp_path / "pose.obj").n_vertices > 0


def test_the_library_still_refuses_a_broken_plugin(broken_plugins_env):
    """Leaving a broken plugin out is the command line's choice; the library raises PluginError."""
    code = ("import sdeform\ntry:\n    sdeform.default_plugin_manager()\nexcept sdeform.PluginError as exc:\n"
            "    print('PluginError', exc)\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=broken_plugins_env,
                         timeout=120)
    assert run.stdout.startswith("PluginError plugin 'broken_import'"), (run.stdout, run.stderr)



def test_main_leaves_the_library_s_plugin_policy_as_it_was(capsys):
    from sdeform import pluginmanager

    assert cli.main(["--version"]) == 0
    assert pluginmanager.skip_broken_plugins(False) is False  # main() restored the strict default


def test_render_onto_a_fifo_is_refused_not_blocking(tmp_path, session_bytes, capsys):
    path, picture = tmp_path / "pose.sdeform", tmp_path / "pose.png"
    path.write_bytes(session_bytes)
    os.mkfifo(picture)  # writing the PNG with open() blocked here until a reader came
    status = cli.main(["render", str(path), str(picture), "--width", "32", "--height", "32"])
    err = capsys.readouterr().err
    _assert_one_line_error(status, err)
    assert "is a pipe (FIFO), not a regular file" in err
