"""The plugin guide cannot go stale: every hook appears in docs/plugins.md with its exact signature.

As datasette's tests/test_docs.py does: the headings of docs/plugins.md's hook
reference are compared with the hook specifications in sdeform/hookspecs.py.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import sdeform
from sdeform import hookspecs

REPO = Path(__file__).resolve().parent.parent
PLUGINS_DOC = REPO / "docs" / "plugins.md"


def _annotation(node) -> str:
    """An annotation as written, with string annotations unquoted."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    return ast.unparse(node)


def _hookspecs() -> dict[str, tuple[str, bool, list]]:
    """Hook name -> (signature text, firstresult, argument names) from sdeform/hookspecs.py's source."""
    tree = ast.parse(Path(hookspecs.__file__).read_text())
    specs = {}
    for node in tree.body:
        if not isinstance(node, ast.FunctionDef):
            continue
        marks = [d for d in node.decorator_list
                 if (isinstance(d, ast.Name) and d.id == "hookspec")
                 or (isinstance(d, ast.Call) and isinstance(d.func, ast.Name) and d.func.id == "hookspec")]
        if not marks:
            continue
        firstresult = any(isinstance(d, ast.Call) and any(
            k.arg == "firstresult" and isinstance(k.value, ast.Constant) and k.value.value for k in d.keywords)
            for d in marks)
        args = ", ".join(f"{a.arg}: {_annotation(a.annotation)}" if a.annotation else a.arg for a in node.args.args)
        returns = f" -> {_annotation(node.returns)}" if node.returns else ""
        specs[node.name] = (f"{node.name}({args}){returns}", firstresult, [a.arg for a in node.args.args])
    return specs


def _sections() -> dict[str, tuple[str, str]]:
    """Hook name -> (heading signature, section text) of the ### `sdeform_...` headings."""
    text = PLUGINS_DOC.read_text()
    found = {}
    parts = re.split(r"^### `([^`]+)`[ \t]*$", text, flags=re.M)
    for heading, body in zip(parts[1::2], parts[2::2]):
        body = re.split(r"^#{1,3} ", body, maxsplit=1, flags=re.M)[0]
        found[heading.split("(")[0]] = (heading, body)
    return found


SPECS = _hookspecs()


def test_the_hookspecs_are_found():
    pm = sdeform.get_plugin_manager(entry_points=False)
    live = {name for name in dir(pm.hook) if name.startswith("sdeform_")}
    assert set(SPECS) == live and len(SPECS) >= 8
    for name, (_, firstresult, argnames) in SPECS.items():
        spec = getattr(pm.hook, name).spec
        assert list(spec.argnames) == argnames
        assert bool(spec.opts.get("firstresult")) == firstresult


@pytest.mark.parametrize("name", sorted(SPECS))
def test_every_hook_is_documented_with_its_exact_signature(name):
    sections = _sections()
    assert name in sections, f"docs/plugins.md has no '### `{SPECS[name][0]}`' heading"
    heading, body = sections[name]
    assert heading == SPECS[name][0], f"docs/plugins.md documents {heading!r}, the hookspec is {SPECS[name][0]!r}"
    assert len(body.split()) >= 20, f"the section of {name} says too little"
    if SPECS[name][1]:
        assert "firstresult" in body, f"{name} is a firstresult hook; its section must say so"


def test_no_documented_hook_is_stale():
    assert set(_sections()) <= set(SPECS), f"documented hooks that do not exist: {set(_sections()) - set(SPECS)}"


def test_the_session_format_doc_names_every_payload_field():
    from sdeform import session

    text = (REPO / "docs" / "session-format.md").read_text()
    for key in (*session._CONTAINER_KEYS, *session._PAYLOAD_KEYS, *session._STATE_KEYS, *session._COMPONENT_KEYS,
                "commands", "index", "clean_index", "n_frames"):
        assert f"`{key}`" in text, f"docs/session-format.md does not describe field {key!r}"
    assert f"format version **{session.FORMAT_VERSION}**" in text
