"""The task-file schema is the one declaration: the docs table, the reader, to_dict, the defaults.

And ``Task.replace`` checks what a change reaches, not the whole task again.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from pathlib import Path

import numpy as np
import pytest

from pibb_tl.dmp import DMP
from pibb_tl.task import (
    KEYS, RULES, CostSettings, Task, TaskFileError, TaskReader, builtin_tasks, keys_table, load_task,
    section_keys,
)

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_table_of_task_file_keys_is_the_generated_one():
    text = README.read_text(encoding="utf-8")
    found = re.search(r"<!-- task-keys:start -->\n(.*?)<!-- task-keys:end -->", text, re.S)
    assert found, "README.md has no task-keys table"
    assert found.group(1) == keys_table(), "regenerate it with pibb_tl.task.keys_table()"


def test_every_key_is_in_the_table_and_every_table_allows_its_keys():
    table = keys_table()
    assert all(f"`{k.key}`" in table for k in KEYS)
    assert section_keys("dmp") == {"basis", "alpha_z", "beta_z", "scaling", "amplitude", "init"}
    assert section_keys("cost") == {"mode", "margin", "path_length", "goal"}
    assert section_keys("objects") == {"bottles", "rack"}


def test_the_dmp_defaults_have_one_home_the_dmp():
    dmp = {name: p.default for name, p in inspect.signature(DMP).parameters.items()}
    fields = {f.name: f.default for f in dataclasses.fields(Task)}
    for name in ("n_basis", "alpha_z", "beta_z", "scaling", "amplitude"):
        assert fields[name] == dmp[name]
    read = load_task("case1")  # a file without [dmp] basis or alpha_z
    assert (read.n_basis, read.alpha_z) == (dmp["n_basis"], dmp["alpha_z"])


def test_the_cost_settings_default_to_the_schema():
    task = Task.from_dict({k: v for k, v in load_task("case1").to_dict().items() if k != "cost"})
    assert task.cost_settings == CostSettings(margin=task.scales.margin)
    assert (task.cost_mode, task.path_weight, task.goal_weight) == ("margin", 0.02, 1.0)


@pytest.mark.parametrize("name", builtin_tasks())
def test_to_dict_reads_back_into_the_same_task(name):
    task = load_task(name)
    again = Task.from_dict(task.to_dict(), source=task.source)
    for field in dataclasses.fields(Task):
        a, b = getattr(task, field.name), getattr(again, field.name)
        assert np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b, field.name


def _ran(monkeypatch) -> list[str]:
    ran: list[str] = []
    for rule in RULES:
        method = getattr(TaskReader, rule.name)

        def counted(self, data, fields, _method=method, _name=rule.name):
            ran.append(_name)
            return _method(self, data, fields)

        monkeypatch.setattr(TaskReader, rule.name, counted)
    return ran


def test_replace_runs_only_the_rules_a_change_reaches(monkeypatch):
    task = load_task("ur5e-reagent")
    ran = _ran(monkeypatch)
    cheaper = task.replace(**{"cost.margin": 0.05})
    assert ran == ["top", "cost", "explicit"]  # not the reach, not the demo, not the formula
    assert cheaper.margin == 0.05 and "cost.margin" in cheaper.explicit and cheaper.checked
    ran.clear()
    task.replace(formula="F A & G !O")
    assert "formula" in ran and "robot_checks" not in ran and "regions" not in ran


@pytest.mark.parametrize("changes, in_the_file", [
    ({"cost.margin": 0.05}, {"cost": {"margin": 0.05}}),
    ({"cost.mode": "satisfy", "cost.goal": 0.0}, {"cost": {"mode": "satisfy", "goal": 0.0}}),
    ({"formula": "F B & G !O"}, {"formula": "F B & G !O"}),
    ({"dmp.scaling": "g-y0"}, {"dmp": {"scaling": "g-y0"}}),
    ({"smoothing.k1": 30.0}, {"smoothing": {"k1": 30.0}}),
    ({"duration": 2.0}, {"duration": 2.0}),
    ({"pibb.samples": 8}, {"pibb": {"samples": 8}}),
])
def test_replace_gives_what_reading_the_changed_file_gives(changes, in_the_file):
    task = load_task("case2-prefer-b")
    data = task.to_dict()
    for key, value in in_the_file.items():  # the file as a user would edit it
        data[key] = {**data.get(key, {}), **value} if isinstance(value, dict) else value
    replaced, read = task.replace(**changes), Task.from_dict(data, source=task.source)
    for field in dataclasses.fields(Task):
        a, b = getattr(replaced, field.name), getattr(read, field.name)
        assert np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b, field.name


def test_replace_still_refuses_what_the_file_would():
    task = load_task("case1")
    with pytest.raises(TaskFileError, match="cost.margin"):
        task.replace(**{"cost.margin": -1.0})
    with pytest.raises(TaskFileError, match="cost.typo"):
        task.replace(**{"cost.typo": 1.0})
    with pytest.raises(TaskFileError, match="formula"):
        task.replace(formula="F Nowhere")


def test_one_function_computes_the_episode_cost():
    task = load_task("case1")
    Y = np.stack([np.linspace(task.start, task.goal, task.n_steps)] * 2)
    rho = task.robustness(Y, smooth=True)
    terms = task.episode_cost(rho, Y)
    assert np.array_equal(terms.total, terms.robustness + terms.path + terms.goal)
    assert np.array_equal(task.cost(Y), terms.total)
