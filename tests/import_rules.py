"""The import rules of docs/ARCHITECTURE.md, as a checker over any source tree.

``tests/test_architecture.py`` runs it on the project and, to prove that it can
fail, on small trees with one broken rule each. Every import counts: at module
level, inside functions, under ``if TYPE_CHECKING:`` and through
``importlib.import_module("pibb_tl....")``.

The rules:

- **no cycle**, between modules, and between the units below (a package, or a
  top-level module);
- **private stays private**: a private module (``_x``) is imported only from
  inside its package, a private name (``_y``) only inside its module;
- **one home per name**: a module's ``__all__`` lists only names it defines
  (a package's ``__init__``, its face, lists its modules' names);
- **layers**: a unit imports its own layer and the ones below it.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass, field
from pathlib import Path

#: The layers, lowest first: the units (a package or a top-level module, by dotted name) in each.
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("foundations", ("pibb_tl.errors", "pibb_tl.validate", "pibb_tl.files", "pibb_tl.palette", "pibb_tl.tasks",
                     "pibb_tl.assets")),
    ("maths", ("pibb_tl.regions", "pibb_tl.logic", "pibb_tl.dmp", "pibb_tl.optim", "pibb_tl.video")),
    ("robot", ("pibb_tl.envs.arm", "pibb_tl.envs.grasp", "pibb_tl.envs.robots")),
    ("task", ("pibb_tl.task", "pibb_tl.diagnosis", "pibb_tl.plots")),
    ("envs", ("pibb_tl.envs",)),
    ("training", ("pibb_tl.training", "pibb_tl.recording", "pibb_tl.report", "pibb_tl.reproduction",
                  "pibb_tl.export", "pibb_tl.sweep")),
    ("interface", ("pibb_tl.cli", "pibb_tl")),
]


@dataclass(frozen=True)
class Import:
    """One import: ``source`` (a module) imports ``target`` (a module) for ``names`` (empty: the module)."""

    source: str
    target: str
    names: tuple[str, ...]
    line: int


@dataclass
class Tree:
    """The modules of a source tree: dotted name -> file, and which of them are packages."""

    modules: dict[str, Path] = field(default_factory=dict)

    @classmethod
    def of(cls, roots: dict[str, Path]) -> Tree:
        """``roots``: dotted package name -> its folder (``{"pibb_tl": ..., "pibb_tl.envs": ...}``)."""
        tree = cls()
        for prefix, folder in roots.items():
            for path in sorted(folder.rglob("*.py")):
                parts = list(path.relative_to(folder).with_suffix("").parts)
                if parts[-1] == "__init__":
                    parts = parts[:-1]
                tree.modules[".".join([prefix, *parts])] = path
        return tree

    def is_package(self, name: str) -> bool:
        return self.modules[name].name == "__init__.py"

    def unit(self, name: str) -> str:
        """The unit a module belongs to: its innermost package, or itself if a top-level module."""
        if self.is_package(name):
            return name
        parent = name.rsplit(".", 1)[0]
        return name if parent == name.split(".")[0] else parent

    def imports(self, name: str) -> list[Import]:
        """Every project import of module ``name``."""
        path = self.modules[name]
        package = name if self.is_package(name) else name.rsplit(".", 1)[0]
        root = name.split(".")[0]
        found: list[Import] = []
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if target.split(".")[0] != root:
                    continue
                plain = []
                for alias in node.names:
                    if f"{target}.{alias.name}" in self.modules:
                        found.append(Import(name, f"{target}.{alias.name}", (), node.lineno))
                    else:
                        plain.append(alias.name)
                if plain:
                    found.append(Import(name, target, tuple(plain), node.lineno))
            elif isinstance(node, ast.Import):
                found += [Import(name, a.name, (), node.lineno) for a in node.names if a.name.split(".")[0] == root]
            elif (isinstance(node, ast.Call) and ast.unparse(node.func).endswith("import_module") and node.args
                  and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
                  and node.args[0].value.split(".")[0] == root):
                found.append(Import(name, node.args[0].value, (), node.lineno))
        return found

    def private_attributes(self, name: str) -> list[tuple[str, str, int]]:
        """``(module, attribute, line)`` for each ``alias._private`` where ``alias`` is an imported project module."""
        tree = ast.parse(self.modules[name].read_text())
        aliases: dict[str, str] = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                for imp in self.imports(name):
                    if imp.line == node.lineno and not imp.names:
                        leaf = imp.target.rsplit(".", 1)[1]
                        for a in node.names:
                            if a.name == leaf:
                                aliases[a.asname or a.name] = imp.target
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.asname and a.name in self.modules:
                        aliases[a.asname] = a.name
        out = []
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and _private(node.attr)):
                target = aliases[node.value.id]
                if f"{target}.{node.attr}" in self.modules and _inside(name, target):
                    continue  # a private module of one's own package
                out.append((target, node.attr, node.lineno))
        return out


def _private(part: str) -> bool:
    return part.startswith("_") and not (part.startswith("__") and part.endswith("__"))


def _inside(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def _resolve(tree: Tree, target: str) -> str:
    """The module an import names (``from pkg.mod import name`` names ``pkg.mod``)."""
    while target not in tree.modules and "." in target:
        target = target.rsplit(".", 1)[0]
    return target


def layer_of(unit: str) -> int:
    for index, (_, units) in enumerate(LAYERS):
        if unit in units:
            return index
    raise KeyError(unit)


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """One cycle through each strongly connected component with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def problems(tree: Tree, *, layers: bool = True) -> list[str]:
    """Every broken rule of ``tree``, one line each (empty: the tree keeps them all)."""
    found: list[str] = []
    module_edges: dict[str, set[str]] = {m: set() for m in tree.modules}
    unit_edges: dict[str, set[str]] = {}
    root = next(iter(tree.modules)).split(".")[0]
    for name in tree.modules:
        for imp in tree.imports(name):
            target = _resolve(tree, imp.target)
            if target not in tree.modules:
                found.append(f"{name}:{imp.line}: imports {imp.target}, which is not a module of the tree")
                continue
            if target != name:
                module_edges[name].add(target)
            # a private module (any private part of its dotted name) only from inside its package
            parts = target.split(".")
            for i, part in enumerate(parts):
                if _private(part) and not _inside(name, ".".join(parts[:i])):
                    found.append(f"{name}:{imp.line}: imports private module {target} from outside its package")
                    break
            for n in imp.names:
                if _private(n):
                    found.append(f"{name}:{imp.line}: imports private name {n} of {target}")
            src, dst = tree.unit(name), tree.unit(target)
            # the root package's face imports everything; it is nobody's dependency but its own
            if src != dst and dst != root:
                unit_edges.setdefault(src, set()).add(dst)
                if layers:
                    try:
                        if layer_of(dst) > layer_of(src):
                            found.append(f"{name}:{imp.line}: {src} ({LAYERS[layer_of(src)][0]}) imports {dst} "
                                         f"({LAYERS[layer_of(dst)][0]}), a layer above it")
                    except KeyError as missing:
                        found.append(f"{missing.args[0]} is in no layer of tests/import_rules.py")
        for target, attr, line in tree.private_attributes(name):
            found.append(f"{name}:{line}: uses private name {attr} of {target}")
        if not tree.is_package(name):
            defined, exported = _defined_and_all(tree.modules[name])
            for n in sorted(exported - defined):
                found.append(f"{name}: __all__ lists {n}, which it does not define (a re-export)")
    for cycle in _cycles(module_edges):
        found.append("import cycle between modules: " + " <-> ".join(cycle))
    for cycle in _cycles(unit_edges):
        found.append("import cycle between packages: " + " <-> ".join(cycle))
    return found


def _defined_and_all(path: Path) -> tuple[set[str], set[str]]:
    tree = ast.parse(path.read_text())
    defined: set[str] = set()
    exported: set[str] = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            defined.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                defined.update(n.id for n in ast.walk(t) if isinstance(n, ast.Name))
            if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets) and node.value is not None:
                try:
                    exported = set(ast.literal_eval(node.value))
                except ValueError:
                    pass
    return defined, exported


def long_functions(paths: list[Path], limit: int = 80) -> list[str]:
    """``file:line name (n lines)`` for every function longer than ``limit`` lines (docstring included)."""
    out = []
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                length = node.end_lineno - first + 1
                if length > limit:
                    out.append(f"{path}:{node.lineno} {node.name} ({length} lines)")
    return out


def names_in_doc(doc: str) -> set[str]:
    """The file paths named in backticks in a Markdown text."""
    return set(re.findall(r"`([\w/]+\.py)`", doc))
