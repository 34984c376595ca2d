"""docs/ARCHITECTURE.md stays true: the import rules, the size rules, one row per module.

The rules themselves live in ``tests/import_rules.py``; each is run on the
project and, so that a rule that can no longer fail is noticed, on a small
tree that breaks it (an oracle for the checker).
"""

from __future__ import annotations

import ast
import textwrap
from pathlib import Path

import pytest

import import_rules as rules

ROOT = Path(__file__).resolve().parent.parent
TREE = rules.Tree.of({"pibb_tl": ROOT / "pibb_tl", "pibb_tl.envs": ROOT / "envs"})
LIBRARY = sorted(TREE.modules.values())


def test_the_project_keeps_every_import_rule():
    assert rules.problems(TREE) == []


def test_every_package_and_top_level_module_is_in_a_layer():
    for name in TREE.modules:
        rules.layer_of(TREE.unit(name))


def test_at_most_twelve_modules_sit_directly_in_the_package():
    direct = sorted(p.name for p in (ROOT / "pibb_tl").glob("*.py"))
    assert len(direct) <= 12, direct


def test_no_function_is_longer_than_80_lines():
    assert rules.long_functions(LIBRARY) == []


def test_no_private_mujoco_module_is_imported():
    for path in LIBRARY:
        for node in ast.walk(ast.parse(path.read_text())):
            modules = ([node.module or ""] if isinstance(node, ast.ImportFrom)
                       else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
            assert not any(m.startswith("mujoco._") for m in modules), f"{path} imports {modules}"


def test_every_module_has_a_row_in_the_docs():
    doc = (ROOT / "docs" / "ARCHITECTURE.md").read_text()
    for name, path in TREE.modules.items():
        rel = path.relative_to(ROOT).as_posix()
        if name.split(".")[-1] in ("__main__",):
            continue
        named = f"`{path.parent.relative_to(ROOT).as_posix()}/`" if path.name == "__init__.py" else f"`{path.name}`"
        assert f"`{rel}`" in doc or named in doc, f"docs/ARCHITECTURE.md has no row for {rel}"


# --- the checker can fail: one small tree per broken rule --------------------------------


def _tree(tmp_path: Path, files: dict[str, str]) -> rules.Tree:
    for rel, text in files.items():
        path = tmp_path / "pibb_tl" / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    for folder in [tmp_path / "pibb_tl", *(p for p in (tmp_path / "pibb_tl").rglob("*") if p.is_dir())]:
        (folder / "__init__.py").touch()
    return rules.Tree.of({"pibb_tl": tmp_path / "pibb_tl"})


GOOD = {
    "errors.py": "class PibbTlError(Exception): ...\n",
    "logic/__init__.py": "from pibb_tl.logic._parser import parse\n__all__ = ['parse']\n",
    "logic/_parser.py": "from pibb_tl.errors import PibbTlError\n__all__ = ['parse']\ndef parse(): ...\n",
    "task/__init__.py": "from pibb_tl.task._task import Task\n__all__ = ['Task']\n",
    "task/_task.py": "from pibb_tl.logic import parse\nclass Task: ...\n",
}


def test_the_checker_passes_a_good_tree(tmp_path):
    assert rules.problems(_tree(tmp_path, GOOD)) == []


@pytest.mark.parametrize("broken, expected", [
    ({"logic/_parser.py": "import pibb_tl.task._task\n__all__ = ['parse']\ndef parse(): ...\n"},
     "private module pibb_tl.task._task"),
    ({"logic/_parser.py": "if False:\n    from pibb_tl.task import Task\ndef parse(): ...\n"},
     "import cycle between packages: pibb_tl.logic <-> pibb_tl.task"),
    ({"logic/_parser.py": "import importlib\ndef parse():\n    importlib.import_module('pibb_tl.task')\n"},
     "import cycle between packages"),
    ({"logic/_a.py": "from pibb_tl.logic._b import b\ndef a(): ...\n",
      "logic/_b.py": "from pibb_tl.logic._a import a\ndef b(): ...\n"},
     "import cycle between modules: pibb_tl.logic._a <-> pibb_tl.logic._b"),
    ({"task/_task.py": "from pibb_tl.logic._parser import parse\nclass Task: ...\n"},
     "private module pibb_tl.logic._parser"),
    ({"task/_task.py": "from pibb_tl.logic import _helper\nclass Task: ...\n",
      "logic/__init__.py": "_helper = 1\n"},
     "imports private name _helper"),
    ({"task/_task.py": "from pibb_tl import errors\nclass Task: ...\nerrors._secret\n"},
     "uses private name _secret"),
    ({"task/_other.py": "from pibb_tl.task._task import Task\n__all__ = ['Task']\n"},
     "re-export"),
    ({"errors.py": "from pibb_tl.task import Task\nclass PibbTlError(Exception): ...\n"},
     "a layer above it"),
])
def test_the_checker_catches_each_broken_rule(tmp_path, broken, expected):
    found = rules.problems(_tree(tmp_path, {**GOOD, **broken}))
    assert any(expected in line for line in found), found


def test_the_length_rule_can_fail(tmp_path):
    path = tmp_path / "long.py"
    path.write_text("def f():\n" + "    x = 1\n" * 80)
    assert rules.long_functions([path]) == [f"{path}:1 f (81 lines)"]
