"""The package's import structure, read from the source with ``ast`` (nothing is imported).

Two rules (issue 21):

* no folder cycles: the first-level folders of ``jaxflight/`` (``core``, ``environment``,
  ``control``, ...; the package's own ``__init__`` counts as the folder ``jaxflight``) form a
  graph with an edge A -> B when a module of A imports a module of B, lazy imports inside
  functions included; the graph has no cycle. ``core`` is the ground floor: it imports no other
  folder.
* only the command line (``cli``) imports the package's public ``__init__``; the folders
  import the subpackages they use (so ``import jaxflight`` never runs inside the library).
* no module imports another module's private ``_name`` (``from m import _x`` or ``m._x``).
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "jaxflight"
ROOT = "jaxflight"
#: folders that may import the public ``jaxflight`` namespace (thin users of the library).
ROOT_USERS = {"cli", "__main__"}
#: modules still importing ``jaxflight`` itself, owned by another branch of issue 21: the lead
#: replaces their ``jf.`` names by subpackage imports when merging, then empties this set.
ROOT_USERS_TO_FIX: set = set()


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict:
    """{dotted module name: path} of every Python file of the package."""
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


MODULES = _modules()


def _is_package(name: str) -> bool:
    return (PACKAGE.parent / Path(*name.split(".")) / "__init__.py").exists()


def _folder(module: str) -> str:
    """The first-level folder of a module ("jaxflight" for the package's ``__init__``; the
    entry point ``jaxflight.__main__`` stands above everything, as its own node)."""
    parts = module.split(".")
    if len(parts) >= 2 and _is_package(".".join(parts[:2])):
        return parts[1]
    return "__main__" if module == f"{ROOT}.__main__" else ROOT


def _absolute(module: str, node: ast.ImportFrom) -> str:
    """The absolute name of a ``from ... import`` target."""
    if not node.level:
        return node.module or ""
    base = module.split(".")
    if not _is_package(module):
        base = base[:-1]
    base = base[:len(base) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(module: str, path: Path):
    """Yield (imported module, private name or None, line) for every import in a file; a
    ``from p import x`` yields ``p.x`` when that is a module, else ``p``."""
    tree = ast.parse(path.read_text(), str(path))
    aliases = {}  # local name -> module, to catch attribute access ``alias._name``
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == ROOT:
                    yield a.name, None, node.lineno
                    aliases[a.asname or a.name.split(".")[0]] = a.name if a.asname else ROOT
        elif isinstance(node, ast.ImportFrom):
            target = _absolute(module, node)
            if target.split(".")[0] != ROOT:
                continue
            for a in node.names:
                sub = f"{target}.{a.name}"
                if sub in MODULES:
                    yield sub, None, node.lineno
                    aliases[a.asname or a.name] = sub
                else:
                    private = a.name if a.name.startswith("_") and not a.name.startswith("__") else None
                    yield target, private, node.lineno
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                and node.attr.startswith("_") and not node.attr.startswith("__")
                and f"{aliases[node.value.id]}.{node.attr}" not in MODULES):
            yield aliases[node.value.id], node.attr, node.lineno


def _graph():
    edges = defaultdict(set)  # folder -> folders it imports
    where = {}  # (folder, folder) -> first "module:line" that makes the edge
    private = []
    for module, path in MODULES.items():
        src = _folder(module)
        for target, name, line in _imports(module, path):
            dst = _folder(target)
            if dst != src:
                edges[src].add(dst)
                where.setdefault((src, dst), f"{module}:{line} imports {target}")
            if name is not None and target != module:
                private.append(f"{module}:{line} imports {target}.{name}")
    return edges, where, private


def _cycles(edges) -> list:
    """Strongly connected components of more than one folder (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(set(edges) | {w for ws in edges.values() for w in ws}):
        if v not in index:
            visit(v)
    return out


def test_the_walker_sees_the_package():
    assert {"jaxflight.core.stepping", "jaxflight.core.status", "jaxflight.montecarlo"} <= set(MODULES)
    edges, _, _ = _graph()
    assert "core" in edges["analysis"] and "core" in edges[ROOT]


def test_no_folder_imports_a_folder_that_imports_it_back():
    edges, where, _ = _graph()
    problems = []
    for comp in _cycles(edges):
        links = [where[(a, b)] for a in comp for b in comp if (a, b) in where]
        problems.append(f"cycle {' <-> '.join(comp)}: " + "; ".join(links))
    assert not problems, "\n".join(problems)


def test_the_core_is_the_ground_floor():
    edges, where, _ = _graph()
    assert not edges.get("core"), [where[("core", b)] for b in sorted(edges["core"])]


def test_only_the_command_line_imports_the_package_namespace():
    users = []
    for module, path in MODULES.items():
        if _folder(module) in ROOT_USERS | {ROOT} or module in ROOT_USERS_TO_FIX:
            continue
        users += [f"{module}:{line}" for target, _, line in _imports(module, path) if target == ROOT]
    assert not users, "import the subpackage instead of jaxflight: " + ", ".join(users)


def test_no_module_imports_another_modules_private_name():
    _, _, private = _graph()
    assert not private, "\n".join(private)


def test_no_package_binds_a_name_over_one_of_its_modules():
    """``from .runner import run`` is fine; ``from .run import run`` hides the module ``run``."""
    shadowed = []
    for module, path in MODULES.items():
        if path.name != "__init__.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom):
                target = _absolute(module, node)
                for a in node.names:
                    bound = a.asname or a.name
                    if f"{module}.{bound}" in MODULES and f"{target}.{a.name}" != f"{module}.{bound}":
                        shadowed.append(f"{module}:{node.lineno} binds {bound} over the module {module}.{bound}")
    assert not shadowed, "\n".join(shadowed)
