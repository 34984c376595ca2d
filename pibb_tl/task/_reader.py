"""Reading a task: from a built-in name or a file to TOML, and from TOML to checked fields.

:func:`read_task_file` finds and parses the file; :class:`TaskReader` checks
every key of the result against the schema (``_schema``, :data:`~pibb_tl.task.KEYS`:
the allowed keys and the defaults), one rule per method, in the order of
:data:`RULES` (the first problem found is the one reported). The single values
are checked by :mod:`pibb_tl.validate`, the rest of "validation at the door"
by ``_checks`` and, for what a robot requires, by the robot registry
(:meth:`pibb_tl.envs.robots.Robot.load_problems`). Each rule declares the keys
and fields it reads and the fields it gives, so that
:meth:`~pibb_tl.task.Task.replace` runs again only the rules a change reaches
(:meth:`TaskReader.reread`). Every problem is a
:class:`~pibb_tl.task.TaskFileError` that names the file and the key.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from pibb_tl.task import _checks as checks
from pibb_tl.task import _schema as schema
from pibb_tl import validate as _validate
from pibb_tl.dmp import MAX_GAIN, SCALINGS
from pibb_tl.logic.parser import FormulaSyntaxError, parse
from pibb_tl.logic.robustness import MAX_PARAMETER
from pibb_tl.regions import Region, RegionFieldError, region_from_dict
from pibb_tl.envs.robots import robot_for
from pibb_tl.task._demo import DemoFileError, check_demo_times, read_demo
from pibb_tl.task._scales import task_scales

__all__ = ["RULES", "Rule", "TaskReader", "builtin_tasks", "read_task_file"]


class TaskReader:
    """Validates one task dictionary, blaming the exact key on failure.

    Parameters
    ----------
    data : Mapping
        The task file's content (or a dictionary in its schema).
    source : str
        The file it came from (``<dict>`` for none): every error names it,
        and ``[dmp] init`` is resolved relative to it.
    """

    def __init__(self, data: Mapping[str, Any], source: str) -> None:
        self.data = data
        self.source = source

    def fail(self, key: str | None, message: str) -> schema.TaskFileError:
        """The error to raise for ``key`` (``None``: the whole file)."""
        return schema.TaskFileError(self.source, key, message)

    def table(self, value: Any, key: str, allowed: set[str] | None) -> Mapping[str, Any]:
        """``value`` as a table whose keys are all in ``allowed`` (any key when None)."""
        if not isinstance(value, Mapping):
            raise self.fail(key, f"must be a table, got {type(value).__name__}")
        if allowed is not None:
            for k in value:
                if k not in allowed:
                    raise self.fail(f"{key}.{k}" if key else k,
                                    f"unknown key (allowed: {', '.join(sorted(allowed))})")
        return value

    def checked(self, check: Callable[..., Any], value: Any, key: str, **options: Any) -> Any:
        """``check(value, key, **options)``, a :mod:`pibb_tl.validate` validator, its failure blamed on ``key``."""
        try:
            return check(value, key, **options)
        except _validate.InvalidValue as exc:
            raise self.fail(key, exc.reason) from None

    def number(self, value: Any, key: str, *, positive: bool = False, minimum: float | None = None,
               maximum: float | None = None) -> float:
        """A number (:func:`pibb_tl.validate.number`)."""
        return self.checked(_validate.number, value, key, positive=positive, minimum=minimum, maximum=maximum)

    def integer(self, value: Any, key: str, *, minimum: int | None = None, maximum: int | None = None) -> int:
        """An integer (:func:`pibb_tl.validate.integer`)."""
        return self.checked(_validate.integer, value, key, minimum=minimum, maximum=maximum)

    def vector(self, value: Any, key: str, n: int, bound: float = checks.MAX_LENGTH) -> np.ndarray:
        """A vector of ``n`` numbers at most ``bound`` in absolute value (:func:`pibb_tl.validate.vector`)."""
        return self.checked(_validate.vector, value, key, length=n, bound=bound)

    def choice(self, value: Any, key: str, choices: Sequence[str]) -> str:
        """One of ``choices`` (:func:`pibb_tl.validate.choice`)."""
        return self.checked(_validate.choice, value, key, choices=choices)

    def demo(self, value: Any, dimension: int, duration: float) -> str:
        """``[dmp] init``: a demonstration file, relative to the task file; checked now."""
        if not isinstance(value, str) or not value.strip():
            raise self.fail("dmp.init", f"must be the path of a demonstration CSV (t, x, y[, z]), got {value!r}")
        path = Path(value)
        if not path.is_absolute():
            path = Path(self.source).parent / path
        try:
            check_demo_times(read_demo(path, dimension), duration)
        except DemoFileError as exc:
            raise self.fail("dmp.init", str(exc)) from None
        return str(path.resolve())

    def region(self, value: Any, key: str, dimension: int) -> Region:
        """The region of table ``key``, of the task's dimension and within the task's lengths."""
        self.table(value, key, None)
        try:
            # With the task's dimension, a centre of the wrong length is blamed on `center`.
            region = region_from_dict(dict(value), where=key, dimension=dimension)
        except RegionFieldError as exc:
            # The region's own message starts with `key`; the error shows it once.
            raise self.fail(f"{key}.{exc.field}" if exc.field else key,
                            str(exc).removeprefix(f"{key}: ")) from None
        for field, value in region.to_dict().items():
            values = value if isinstance(value, list) else [value]
            if field != "shape" and any(abs(v) > checks.MAX_LENGTH for v in values):
                raise self.fail(f"{key}.{field}", f"must be at most {checks.MAX_LENGTH:g} m in absolute value "
                                f"(the limit of a task's lengths); got {_validate.shorten(value)}")
        return region

    def region_name(self, rname: Any, key: str, defined: Mapping[str, Region]) -> None:
        """Check that ``rname`` can name a region: an identifier the grammar reads as one, not yet ``defined``."""
        if not isinstance(rname, str) or not (rname.isascii() and rname.isidentifier()):
            raise self.fail(key, "a region name must be ASCII letters, digits and _ (not starting with a digit)")
        if len(rname) > checks.MAX_REGION_NAME:
            raise self.fail(key, f"a region name must be at most {checks.MAX_REGION_NAME} characters; "
                            f"got {len(rname)}")
        if not checks.referenceable(rname):
            raise self.fail(key, f"{rname!r} cannot name a region: the formula grammar reads it as a keyword "
                            "or an operator (docs/grammar.md); rename the region")
        if rname in defined:
            raise self.fail(key, "is defined twice (as a region and as an obstacle)")

    # -- the rules, in the order a file is checked: one function each -----------------
    # Each reads the task-file keys (top-level tables) and the fields it declares in
    # RULES and sets the fields it gives; read() runs them all, reread() the ones a
    # change reaches.

    def top(self, data: Mapping[str, Any], f: dict[str, Any]) -> None:
        """The top-level keys: all known, the required ones given."""
        self.table(data, "", schema.TOP_KEYS)
        for key in schema.REQUIRED_KEYS:
            if key not in data:
                raise self.fail(key, "missing required key")

    def name(self, data: Mapping[str, Any], f: dict[str, Any]) -> None:
        """``name``: one printable line."""
        name = data["name"]
        if not isinstance(name, str) or not name.strip():
            raise self.fail("name", f"must be a non-empty string, got {_validate.shorten(name)}")
        if len(name) > checks.MAX_NAME or not name.isprintable():
            raise self.fail("name", f"must be one line of at most {checks.MAX_NAME} printable characters; "
                            f"got {_validate.shorten(name)}")
        f["name"] = name

    def timing(self, data: Mapping[str, Any], f: dict[str, Any]) -> None:
        """``dimension``, ``start``, ``goal``, ``duration``, ``dt``, and the samples they make."""
        dimension = self.integer(data["dimension"], "dimension")
        if dimension not in (2, 3):
            raise self.fail("dimension", f"must be 2 or 3, got {dimension!r}")
        start = self.vector(data["start"], "start", dimension)
        goal = self.vector(data["goal"], "goal", dimension)
        duration = self.number(data["duration"], "duration", positive=True)
        dt = self.number(data["dt"], "dt", positive=True)
        if dt >= duration:
            raise self.fail("dt", f"must be smaller than duration ({duration}), got {dt}")
        try:
            n_steps = _validate.steps(duration, dt) + 1  # the rule the DMP applies
        except _validate.InvalidValue as exc:
            raise self.fail(exc.name, exc.reason) from None
        if n_steps > checks.MAX_STEPS:
            raise self.fail("duration", f"gives {n_steps} samples per trajectory (duration / dt + 1), more than "
                            f"the limit {checks.MAX_STEPS}: shorten the duration or use a larger dt")
        f.update(dimension=dimension, start=start, goal=goal, duration=duration, dt=dt, n_steps=n_steps)

    def regions(self, data: Mapping[str, Any], f: dict[str, Any]) -> None:
        """``[regions]``, ``[obstacles]`` (with ``measured_on``) and ``human_workspace``."""
        dimension = f["dimension"]
        regions: dict[str, Region] = {}
        obstacles: list[str] = []
        ee_obstacles: list[str] = []
        for section in ("regions", "obstacles"):
            table = self.table(data.get(section, {}), section, None)
            if len(regions) + len(table) > checks.MAX_REGIONS:
                raise self.fail(section, f"more than {checks.MAX_REGIONS} regions and obstacles in all")
            for rname, spec in table.items():
                key = f"{section}.{rname}"
                self.region_name(rname, key, regions)
                spec = dict(self.table(spec, key, None))
                measured_on = spec.pop("measured_on", schema.MEASURED_ON[0])
                if section == "obstacles":
                    self.choice(measured_on, f"{key}.measured_on", schema.MEASURED_ON)
                    obstacles.append(rname)
                    if measured_on == "end_effector":
                        ee_obstacles.append(rname)
                elif "measured_on" in self.table(table[rname], key, None):
                    raise self.fail(f"{key}.measured_on", "is for obstacles only: a region is always measured "
                                    "at the end effector")
                regions[rname] = self.region(spec, key, dimension)
        human = data.get("human_workspace")
        f.update(regions=regions, obstacles=tuple(obstacles), end_effector_obstacles=tuple(ee_obstacles),
                 human_workspace=self.region(human, "human_workspace", dimension) if human is not None else None)

    def robot(self, data: Mapping[str, Any], f: dict[str, Any]) -> None:
        """``robot`` (the registry's names), ``plane_height`` (2-D only) and ``description``."""
        robot = self.choice(data.get("robot", schema.default("robot")), "robot", schema.ROBOTS)
        plane_height = self.number(data.get("plane_height", schema.default("plane_height")), "plane_height",
                                   minimum=-checks.MAX_LENGTH, maximum=checks.MAX_LENGTH)
        if f["dimension"] == 3 and "plane_height" in data:
            raise self.fail("plane_height", "is for 2-D tasks only (the plane z = plane_height a planar UR5e task "
                            "moves on); a 3-D task gives z in its start, goal and regions: remove it")
        description = data.get("description", schema.default("description"))
        if not isinstance(description, str) or len(description) > checks.MAX_DESCRIPTION:
            raise self.fail("description", f"must be a string of at most {checks.MAX_DESCRIPTION} characters")
        f.update(robot=robot, plane_height=plane_height, description=description)

    def dmp(self, data: Mapping[str, Any], f: dict[str, Any]) -> None:
        """``[dmp]``: basis, gains, scaling (with its amplitude) and the demonstration."""
        dmp = self.table(data.get("dmp", {}), "dmp", schema.section_keys("dmp"))
        n_basis = self.integer(dmp.get("basis", schema.default("dmp.basis")), "dmp.basis", minimum=2,
                               maximum=checks.MAX_BASIS)
        alpha_z = self.number(dmp.get("alpha_z", schema.default("dmp.alpha_z")), "dmp.alpha_z", positive=True,
                              maximum=MAX_GAIN)
        beta_z = dmp.get("beta_z", schema.default("dmp.beta_z"))
        if beta_z is not None:
            beta_z = self.number(beta_z, "dmp.beta_z", positive=True, maximum=MAX_GAIN)
        scaling = self.choice(dmp.get("scaling", schema.default("dmp.scaling")), "dmp.scaling", SCALINGS)
        amplitude = dmp.get("amplitude")
        if amplitude is not None:
            if scaling != "amplitude":
                raise self.fail("dmp.amplitude", f'is only used with dmp.scaling = "amplitude"; the scaling is '
                                f'"{scaling}" (set dmp.scaling = "amplitude" or remove the amplitude)')
            amplitude = tuple(self.vector(amplitude, "dmp.amplitude", f["dimension"],
                                          bound=checks.MAX_WEIGHT).tolist())
        elif scaling == "amplitude":
            raise self.fail("dmp.amplitude", 'is required when dmp.scaling = "amplitude"')
        init = dmp.get("init")
        if init is not None:
            init = self.demo(init, f["dimension"], f["duration"])
        f.update(n_basis=n_basis, alpha_z=alpha_z, beta_z=beta_z, scaling=scaling, amplitude=amplitude, init=init)

    def formula(self, data: Mapping[str, Any], f: dict[str, Any]) -> None:
        """``formula``: parsed against the regions, its coordinates and windows within the task."""
        formula_text = data["formula"]
        if not isinstance(formula_text, str):
            raise self.fail("formula", f"must be a string, got {_validate.shorten(formula_text)}")
        try:
            parsed = parse(formula_text, names=f["regions"], context=f"task {f['name']}")
        except FormulaSyntaxError as exc:
            raise self.fail("formula", "\n" + str(exc)) from None
        beyond = sorted("xyz"[a] for a in parsed.axes if a >= f["dimension"])
        if beyond:
            raise self.fail("formula", f"uses coordinate {', '.join(beyond)} but the task has dimension "
                            f"{f['dimension']}")
        self.first(checks.window_problems(parsed, f["dt"], f["n_steps"]))
        f.update(formula_text=formula_text, parsed=parsed,
                 scales=task_scales((f["start"], f["goal"]), f["regions"], parsed.names, f["n_steps"]))

    def smoothing(self, data: Mapping[str, Any], f: dict[str, Any]) -> None:
        """``[smoothing]``: k1, k2, by default from the task's scales."""
        smoothing = self.table(data.get("smoothing", {}), "smoothing", schema.section_keys("smoothing"))
        derived = f["scales"].smoothing
        f["k1"] = self.number(smoothing.get("k1", derived), "smoothing.k1", positive=True, maximum=MAX_PARAMETER)
        f["k2"] = self.number(smoothing.get("k2", derived), "smoothing.k2", positive=True, maximum=MAX_PARAMETER)

    def cost(self, data: Mapping[str, Any], f: dict[str, Any]) -> None:
        """``[cost]``: the :class:`~pibb_tl.task.CostSettings`, the margin by default from the task's scales."""
        cost = self.table(data.get("cost", {}), "cost", schema.section_keys("cost"))
        f["cost_settings"] = schema.CostSettings(
            mode=self.choice(cost.get("mode", schema.default("cost.mode")), "cost.mode", schema.COST_MODES),
            margin=self.number(cost.get("margin", f["scales"].margin), "cost.margin", positive=True,
                               maximum=checks.MAX_LENGTH),
            path_length=self.number(cost.get("path_length", schema.default("cost.path_length")),
                                    "cost.path_length", minimum=0.0, maximum=checks.MAX_WEIGHT),
            goal=self.number(cost.get("goal", schema.default("cost.goal")), "cost.goal", minimum=0.0,
                             maximum=checks.MAX_WEIGHT),
        )

    def memory(self, data: Mapping[str, Any], f: dict[str, Any]) -> None:
        """One PI^BB update's memory (:func:`~pibb_tl.task.memory_estimate`) within the limit."""
        pibb = f["pibb"]
        estimate, account = checks.memory_estimate(f["n_steps"], f["dimension"], f["n_basis"],
                                                   pibb.get("samples", checks.DEFAULT_SAMPLES), f["parsed"])
        if estimate > checks.MAX_MEMORY:
            raise self.fail("pibb.samples" if "samples" in pibb else "duration",
                            f"one PI^BB update would need about {estimate / 2**30:.1f} GiB ({account}), more than "
                            f"the limit {checks.MAX_MEMORY / 2**30:g} GiB: use fewer steps (a shorter duration or "
                            "a larger dt), fewer basis functions or fewer samples")

    def robot_checks(self, data: Mapping[str, Any], f: dict[str, Any]) -> None:
        """What the robot checks at load (:meth:`pibb_tl.envs.robots.Robot.load_problems`; the UR5e: table, reach)."""
        geometry = SimpleNamespace(**{k: f[k] for k in _GEOMETRY}, objects=data.get("objects"))
        self.first(robot_for(f["robot"]).load_problems(geometry))

    def objects_formula(self, data: Mapping[str, Any], f: dict[str, Any]) -> None:
        """No time window with ``[objects]`` (:func:`~pibb_tl.task.objects_problems`)."""
        self.first(checks.objects_problems(f["objects"], f["parsed"]))

    def explicit(self, data: Mapping[str, Any], f: dict[str, Any]) -> None:
        """The method settings the file set itself (:attr:`~pibb_tl.task.Task.explicit`)."""
        f["explicit"] = frozenset(
            f"{section}.{key}" for section in ("dmp", "smoothing", "cost") for key in data.get(section, {})
            if f"{section}.{key}" in schema.METHOD_KEYS
        )

    def first(self, problems: Sequence[tuple[str, str]]) -> None:
        """Raise the first of ``(key, message)`` problems, if any."""
        if problems:
            raise self.fail(*problems[0])

    def read(self) -> dict[str, Any]:
        """The fields of the :class:`~pibb_tl.task.Task`, every key checked (every rule of :data:`RULES`).

        Returns
        -------
        dict
            Keyword arguments of ``Task``.

        Raises
        ------
        TaskFileError
            The first problem found, with its key.
        """
        fields: dict[str, Any] = {}
        for rule in RULES:
            getattr(self, rule.name)(self.data, fields)
        return {k: v for k, v in fields.items() if k not in _DERIVED} | {"source": self.source}

    def reread(self, known: Mapping[str, Any], changed: Collection[str]) -> dict[str, Any]:
        """The fields after a change of some keys: only the rules the change reaches run again.

        Parameters
        ----------
        known : Mapping
            The fields (and :data:`_DERIVED` values) before the change.
        changed : collection of str
            The top-level keys (tables) that changed.

        Returns
        -------
        dict
            The fields that the rules run again gave; the others are unchanged.
        """
        fields: dict[str, Any] = {}
        dirty: set[str] = set()
        for rule in RULES:
            if rule.name == "top" or rule.keys & set(changed) or rule.needs & dirty:
                getattr(self, rule.name)(self.data, _Overlay(fields, known))
                dirty |= rule.gives
        return {k: v for k, v in fields.items() if k not in _DERIVED}

    def objects(self, data: Mapping[str, Any], f: dict[str, Any]) -> None:
        """``[objects]``: region names of the bottles and of the rack (a robot that holds objects, planar)."""
        f["objects"] = self.object_names(data.get("objects"), f["robot"], f["dimension"], f["regions"],
                                         f["obstacles"])

    def object_names(self, value: Any, robot: str, dimension: int, regions: Mapping[str, Region],
                     obstacles: Sequence[str]) -> dict[str, Any]:
        """The ``[objects]`` table checked: ``{"bottles": (region, ...), "rack": region}``, or empty."""
        if value is None:
            return {}
        table = self.table(value, "objects", schema.section_keys("objects"))
        if not robot_for(robot).holds_objects or dimension != 2:
            raise self.fail("objects", 'bottles and a rack need a planar UR5e task (robot = "ur5e", dimension = 2)')
        bottles = table.get("bottles")
        if not isinstance(bottles, list) or not bottles or not all(isinstance(b, str) for b in bottles):
            raise self.fail("objects.bottles", f"must be a non-empty list of region names, got {bottles!r}")
        rack = table.get("rack")
        if not isinstance(rack, str):
            raise self.fail("objects.rack", f"must be a region name, got {rack!r}")
        for key, name in [("objects.bottles", b) for b in bottles] + [("objects.rack", rack)]:
            if name not in regions or name in obstacles:
                raise self.fail(key, f"{name!r} is not a region of the task (obstacles cannot hold objects)")
        if len(set(bottles)) != len(bottles) or rack in bottles:
            raise self.fail("objects", "each bottle and the rack need a region of their own")
        self.first(robot_for(robot).layout_problems(bottles, rack, regions, obstacles))
        return {"bottles": tuple(bottles), "rack": rack}

    def pibb(self, data: Mapping[str, Any], f: dict[str, Any]) -> None:
        """The ``[pibb]`` table, checked: integers are integers, bounds, and the lambdas together."""
        pibb = dict(self.table(data.get("pibb", {}), "pibb", schema.PIBB_KEYS))
        lows = {"seed": 0, "patience": 1}
        for key, value in pibb.items():
            if key == "lambda_max" and value is None:
                continue
            if key in schema.PIBB_INTEGERS:
                self.integer(value, f"pibb.{key}", minimum=lows.get(key, 1),
                             maximum=checks.MAX_SAMPLES if key == "samples" else None)
            else:
                self.number(value, f"pibb.{key}", positive=True, maximum=checks.MAX_WEIGHT)
        lmax = pibb.get("lambda_max")
        if lmax is not None:
            if "lambda_min" not in pibb:
                # The default lambda_min is the method's: (0.05 L)^2 for the default
                # method, 0.05 for --method paper, so no bound can be checked alone.
                raise self.fail("pibb.lambda_max", "needs pibb.lambda_min in the same table (the default "
                                "lambda_min depends on the training method)")
            if lmax < pibb["lambda_min"]:
                raise self.fail("pibb.lambda_max", f"must be >= pibb.lambda_min ({pibb['lambda_min']!r}); "
                                f"got {lmax!r}")
        f["pibb"] = pibb


@dataclass(frozen=True)
class Rule:
    """One rule of the reader: the method ``name`` reads ``keys`` (top-level) and the fields ``needs``, sets ``gives``."""

    name: str
    keys: frozenset[str]
    needs: frozenset[str]
    gives: frozenset[str]


def _rule(name: str, keys: str, needs: str, gives: str) -> Rule:
    return Rule(name, frozenset(keys.split()), frozenset(needs.split()), frozenset(gives.split()))


#: The reader's rules in the order a file is checked (the first problem is the one reported).
RULES: tuple[Rule, ...] = (
    _rule("top", "", "", ""),
    _rule("name", "name", "", "name"),
    _rule("timing", "dimension start goal duration dt", "", "dimension start goal duration dt n_steps"),
    _rule("regions", "regions obstacles human_workspace", "dimension",
          "regions obstacles end_effector_obstacles human_workspace"),
    _rule("robot", "robot plane_height description", "dimension", "robot plane_height description"),
    _rule("dmp", "dmp", "dimension duration", "n_basis alpha_z beta_z scaling amplitude init"),
    _rule("formula", "formula", "name regions dimension dt n_steps start goal", "formula_text parsed scales"),
    _rule("smoothing", "smoothing", "scales", "k1 k2"),
    _rule("cost", "cost", "scales", "cost_settings"),
    _rule("pibb", "pibb", "", "pibb"),
    _rule("memory", "", "n_steps dimension n_basis pibb parsed", ""),
    _rule("robot_checks", "objects", "robot dimension start goal plane_height dt regions obstacles", ""),
    _rule("objects", "objects", "robot dimension regions obstacles", "objects"),
    _rule("objects_formula", "", "objects parsed", ""),
    _rule("explicit", "dmp smoothing cost", "", "explicit"),
)
#: What the rules pass on that is not a Task field (the Task derives them again).
_DERIVED = {"n_steps", "parsed", "scales"}
#: The fields a robot's load checks read (:class:`pibb_tl.envs.robots.TaskGeometry`, with ``objects``).
_GEOMETRY = ("dimension", "start", "goal", "plane_height", "dt", "regions", "obstacles")


class _Overlay(dict):
    """The fields being read again, falling back to the ones known before (a task's)."""

    def __init__(self, fields: dict[str, Any], known: Mapping[str, Any]) -> None:
        super().__init__()
        self.fields, self.known = fields, known

    def __getitem__(self, key: str) -> Any:
        return self.fields[key] if key in self.fields else self.known[key]

    def __setitem__(self, key: str, value: Any) -> None:
        self.fields[key] = value

    def update(self, *args: Any, **kwargs: Any) -> None:  # type: ignore[override]
        self.fields.update(*args, **kwargs)


def builtin_tasks() -> list[str]:
    """Names of the built-in tasks, sorted."""
    folder = resources.files("pibb_tl.tasks")
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def read_task_file(task: str | Path) -> tuple[str, Mapping[str, Any]]:
    """Find a task by built-in name or path and parse its TOML.

    Parameters
    ----------
    task : str or Path
        A built-in name (see :func:`builtin_tasks`) or a path to a task file.

    Returns
    -------
    source : str
        The name errors and ``[dmp] init`` refer to: ``<name>.toml`` for a
        built-in task, the path as given for a file.
    data : Mapping
        The parsed TOML, not yet checked (:class:`TaskReader` does).

    Raises
    ------
    TaskFileError
        No such built-in task or file, or a file that cannot be read or is
        not valid TOML (:mod:`pibb_tl.task`).
    """
    text_name = str(task)
    path = Path(text_name)
    try:
        builtin = resources.files("pibb_tl.tasks") / f"{text_name}.toml"
        if not path.suffix and "/" not in text_name and builtin.is_file():
            source, text = f"{text_name}.toml", builtin.read_text(encoding="utf-8")
        elif path.is_file():
            source, text = text_name, checks.read_text(path)
        elif path.exists():
            raise checks.Unreadable("is not a regular file (a folder or a device?)")
        else:
            raise schema.TaskFileError(
                text_name, None,
                f"no task named {_validate.shorten(text_name)}: not a built-in task "
                f"({', '.join(builtin_tasks())}) and no such file",
            )
        data = checks.parse_toml(text)
    except checks.Unreadable as exc:
        raise schema.TaskFileError(text_name, None, str(exc)) from None
    except OSError as exc:  # a name the system refuses (too long, a loop of links...)
        raise schema.TaskFileError(text_name, None, f"cannot open the task file: {exc.strerror or exc}") from None
    return source, data
