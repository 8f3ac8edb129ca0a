"""The import rules of docs/architecture.md, checked on the source.

* ``sdeform/`` (the core) is a one-way stack: no import cycle among its
  modules, counting imports inside functions too (a late import hides a
  cycle, it does not remove it); names imported only for type annotations
  (``if TYPE_CHECKING:``) are not imports at run time and do not count.
* Nothing in ``sdeform/`` or ``plugins/`` imports ``sdeform_apps``; nothing in
  ``sdeform/`` imports Open3D.
* No module but ``sdeform/document.py`` touches a Document's private
  attributes, and no shipped module (nor the sample third-party plugin)
  imports another module's private names or reads them off an imported module.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
#: Folder -> import name of the three packages, and the sample third-party plugin.
PACKAGES = {"sdeform": "sdeform", "plugins": "sdeform_builtins", "apps": "sdeform_apps",
            "tests/sample_plugin/sdeform_sample_plugin": "sdeform_sample_plugin"}


def _modules(folder: str) -> dict[str, Path]:
    """Import name -> file of every module under ``folder``."""
    base, out = REPO / folder, {}
    for path in sorted(base.rglob("*.py")):
        if "build" in path.relative_to(REPO).parts:
            continue
        parts = list(path.relative_to(base).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join([PACKAGES[folder], *parts])] = path
    return out


def _runtime_nodes(tree: ast.AST):
    """Every node of ``tree`` except those under ``if TYPE_CHECKING:`` (type names, never imported at run time)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        yield node
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and ast.unparse(child.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING"):
                stack.extend(child.orelse)
                continue
            stack.append(child)


def _imports(name: str, path: Path) -> list[tuple[str, list[str], int]]:
    """(module imported, names taken from it, line) for every import run at any time, wherever it is."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in _runtime_nodes(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(a.name, [], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.append((module, [a.name for a in node.names], node.lineno))
    return found


def _resolve(module: str, names: list[str], known: set[str]) -> list[str]:
    """The known modules an import statement loads (``from pkg import mod`` loads ``pkg.mod``)."""
    out = [module] if module in known else []
    out += [f"{module}.{n}" for n in names if f"{module}.{n}" in known]
    return out


ALL = {k: v for folder in PACKAGES for k, v in _modules(folder).items()}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle in ``graph`` (as a list of modules, first = last), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_core_has_no_import_cycle():
    core = {k: v for k, v in ALL.items() if k.split(".")[0] == "sdeform"}
    graph = {}
    for name, path in core.items():
        targets = set()
        for module, names, _ in _imports(name, path):
            # ``sdeform/__init__.py`` gathers the public API from every module; only
            # imports of it from inside the core would close a loop through it.
            targets.update(t for t in _resolve(module, names, set(core)) if t != name)
        graph[name] = targets
    graph["sdeform"] = set()  # the package's own re-exports are the top of the stack
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))


def test_the_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


@pytest.mark.parametrize("package, banned", [
    ("sdeform", "sdeform_apps"), ("sdeform_builtins", "sdeform_apps"), ("sdeform", "open3d"),
    ("sdeform", "sdeform_builtins"),
])
def test_lower_layers_never_import_higher_ones(package, banned):
    offending = [f"{path.relative_to(REPO)}:{line} imports {module}"
                 for name, path in ALL.items() if name.split(".")[0] == package
                 for module, _, line in _imports(name, path) if module.split(".")[0] == banned]
    assert not offending, offending


def _document_privates() -> set[str]:
    """The underscore attributes and methods of class Document."""
    tree = ast.parse((REPO / "sdeform" / "document.py").read_text())
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "Document")
    names = {n.name for n in cls.body if isinstance(n, ast.FunctionDef) and n.name.startswith("_")
             and not n.name.endswith("__")}
    for node in ast.walk(cls):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "self" \
                and node.attr.startswith("_") and not node.attr.endswith("__"):
            names.add(node.attr)
    return names


def test_no_module_touches_a_documents_private_attributes():
    privates = _document_privates()
    assert {"_state", "_run"} <= privates  # the rule is about something real
    offending = []
    for name, path in ALL.items():
        if name == "sdeform.document":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr in privates \
                    and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                offending.append(f"{path.relative_to(REPO)}:{node.lineno} {ast.unparse(node)}")
    assert not offending, offending


def test_no_module_imports_another_modules_private_names():
    offending = []
    for name, path in ALL.items():
        imported_modules = {}
        for module, names, line in _imports(name, path):
            for n in names:
                if n.startswith("_") and not n.startswith("__") and f"{module}.{n}" not in ALL:
                    offending.append(f"{path.relative_to(REPO)}:{line} imports {n} from {module}")
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    imported_modules[a.asname or a.name.split(".")[0]] = a.name
            elif isinstance(node, ast.ImportFrom):
                for a in node.names:
                    imported_modules.setdefault(a.asname or a.name, f"{node.module}.{a.name}")
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                    and node.attr.startswith("_") and not node.attr.startswith("__"):
                target = imported_modules.get(node.value.id, "")
                if target.split(".")[0] in {n.split(".")[0] for n in ALL}:
                    offending.append(f"{path.relative_to(REPO)}:{node.lineno} reads {ast.unparse(node)}")
    assert not offending, offending


def test_private_modules_are_imported_only_inside_their_package():
    """``sdeform_builtins._open3d_raycast`` and the like serve their own package, nobody else."""
    offending = []
    for name, path in ALL.items():
        for module, names, line in _imports(name, path):
            for target in [module] + [f"{module}.{n}" for n in names]:
                parts = target.split(".")
                if any(p.startswith("_") and not p.startswith("__") for p in parts[1:]) \
                        and target in ALL and parts[0] != name.split(".")[0]:
                    offending.append(f"{path.relative_to(REPO)}:{line} imports {target}")
    assert not offending, offending


def test_importing_the_core_loads_neither_open3d_nor_the_apps():
    code = ("import sys, sdeform, sdeform.session, sdeform.replay, sdeform.curvature, sdeform.lines; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('open3d', 'sdeform_apps', 'sdeform_builtins')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout
