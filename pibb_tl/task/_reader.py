"""Reading a task: from a built-in name or a file to TOML, and from TOML to checked fields.

:func:`read_task_file` finds and parses the file; :class:`TaskReader` checks
every key of the result against the schema (:mod:`pibb_tl.task`),
with the single values checked by :mod:`pibb_tl.validate` and the rest of
"validation at the door" by :mod:`pibb_tl.task`, and returns the
fields of a :class:`~pibb_tl.task.Task`. Every problem is a
:class:`~pibb_tl.task.TaskFileError` that names the file and the key.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from pibb_tl.task import _checks as checks
from pibb_tl.task import _schema as schema
from pibb_tl import validate as _validate
from pibb_tl.dmp import MAX_GAIN, SCALINGS
from pibb_tl.logic.parser import FormulaSyntaxError, parse
from pibb_tl.logic.robustness import MAX_PARAMETER
from pibb_tl.regions import Region, RegionFieldError, region_from_dict
from pibb_tl.task._scales import task_scales

__all__ = ["TaskReader", "builtin_tasks", "read_task_file"]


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
        from pibb_tl.task._demo import DemoFileError, check_demo_times, read_demo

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

    def read(self) -> dict[str, Any]:
        """The fields of the :class:`~pibb_tl.task.Task`, every key checked.

        Returns
        -------
        dict
            Keyword arguments of ``Task``.

        Raises
        ------
        TaskFileError
            The first problem found, with its key.
        """
        data = self.table(self.data, "", schema.TOP_KEYS)
        for key in schema.REQUIRED_KEYS:
            if key not in data:
                raise self.fail(key, "missing required key")
        name = data["name"]
        if not isinstance(name, str) or not name.strip():
            raise self.fail("name", f"must be a non-empty string, got {_validate.shorten(name)}")
        if len(name) > checks.MAX_NAME or not name.isprintable():
            raise self.fail("name", f"must be one line of at most {checks.MAX_NAME} printable characters; "
                            f"got {_validate.shorten(name)}")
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
                measured_on = spec.pop("measured_on", "robot")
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
        human_region = self.region(human, "human_workspace", dimension) if human is not None else None

        robot = self.choice(data.get("robot", "point"), "robot", schema.ROBOTS)
        plane_height = self.number(data.get("plane_height", 0.0), "plane_height",
                                   minimum=-checks.MAX_LENGTH, maximum=checks.MAX_LENGTH)
        if dimension == 3 and "plane_height" in data:
            raise self.fail("plane_height", "is for 2-D tasks only (the plane z = plane_height a planar UR5e task "
                            "moves on); a 3-D task gives z in its start, goal and regions: remove it")
        description = data.get("description", "")
        if not isinstance(description, str) or len(description) > checks.MAX_DESCRIPTION:
            raise self.fail("description", f"must be a string of at most {checks.MAX_DESCRIPTION} characters")

        dmp = self.table(data.get("dmp", {}), "dmp", schema.DMP_KEYS)
        n_basis = self.integer(dmp.get("basis", 10), "dmp.basis", minimum=2, maximum=checks.MAX_BASIS)
        alpha_z = self.number(dmp.get("alpha_z", 25.0), "dmp.alpha_z", positive=True, maximum=MAX_GAIN)
        beta_z = dmp.get("beta_z")
        if beta_z is not None:
            beta_z = self.number(beta_z, "dmp.beta_z", positive=True, maximum=MAX_GAIN)
        scaling = self.choice(dmp.get("scaling", schema.DEFAULT_SCALING), "dmp.scaling", SCALINGS)
        amplitude = dmp.get("amplitude")
        if amplitude is not None:
            if scaling != "amplitude":
                raise self.fail("dmp.amplitude", f'is only used with dmp.scaling = "amplitude"; the scaling is '
                                f'"{scaling}" (set dmp.scaling = "amplitude" or remove the amplitude)')
            amplitude = tuple(self.vector(amplitude, "dmp.amplitude", dimension, bound=checks.MAX_WEIGHT).tolist())
        elif scaling == "amplitude":
            raise self.fail("dmp.amplitude", 'is required when dmp.scaling = "amplitude"')
        init = dmp.get("init")
        if init is not None:
            init = self.demo(init, dimension, duration)

        formula_text = data["formula"]
        if not isinstance(formula_text, str):
            raise self.fail("formula", f"must be a string, got {_validate.shorten(formula_text)}")
        try:
            parsed = parse(formula_text, names=regions, context=f"task {name}")
        except FormulaSyntaxError as exc:
            raise self.fail("formula", "\n" + str(exc)) from None
        names = parsed.names
        beyond = sorted("xyz"[a] for a in parsed.axes if a >= dimension)
        if beyond:
            raise self.fail("formula", f"uses coordinate {', '.join(beyond)} but the task has dimension {dimension}")
        problems = checks.window_problems(parsed, dt, n_steps)
        if problems:
            raise self.fail(*problems[0])
        scales = task_scales((start, goal), regions, names, n_steps)

        smoothing = self.table(data.get("smoothing", {}), "smoothing", schema.SMOOTHING_KEYS)
        k1 = self.number(smoothing.get("k1", scales.smoothing), "smoothing.k1", positive=True, maximum=MAX_PARAMETER)
        k2 = self.number(smoothing.get("k2", scales.smoothing), "smoothing.k2", positive=True, maximum=MAX_PARAMETER)

        cost = self.table(data.get("cost", {}), "cost", schema.COST_KEYS)
        cost_mode = self.choice(cost.get("mode", schema.DEFAULT_COST_MODE), "cost.mode", schema.COST_MODES)
        margin = self.number(cost.get("margin", scales.margin), "cost.margin", positive=True,
                             maximum=checks.MAX_LENGTH)
        path_weight = self.number(cost.get("path_length", schema.DEFAULT_PATH_WEIGHT), "cost.path_length", minimum=0.0,
                                  maximum=checks.MAX_WEIGHT)
        goal_weight = self.number(cost.get("goal", schema.DEFAULT_GOAL_WEIGHT), "cost.goal", minimum=0.0,
                                  maximum=checks.MAX_WEIGHT)

        pibb = self.pibb(dict(self.table(data.get("pibb", {}), "pibb", schema.PIBB_KEYS)))
        estimate, account = checks.memory_estimate(n_steps, dimension, n_basis,
                                                   pibb.get("samples", checks.DEFAULT_SAMPLES), parsed)
        if estimate > checks.MAX_MEMORY:
            raise self.fail("pibb.samples" if "samples" in pibb else "duration",
                            f"one PI^BB update would need about {estimate / 2**30:.1f} GiB ({account}), more than "
                            f"the limit {checks.MAX_MEMORY / 2**30:g} GiB: use fewer steps (a shorter duration or "
                            "a larger dt), fewer basis functions or fewer samples")
        if robot == "ur5e":
            # The table first: a point under it is blamed on the table, not on the reach.
            problems = checks.table_problems(dimension, start, goal, plane_height, regions, tuple(obstacles),
                                             data.get("objects"))
            if problems:
                raise self.fail(*problems[0])
            problems = checks.ur5e_problems(dimension, start, goal, plane_height, dt, regions, tuple(obstacles))
            if problems:
                raise self.fail(*problems[0])

        objects = self.objects(data.get("objects"), robot, dimension, regions, obstacles)
        problems = checks.objects_problems(objects, parsed)
        if problems:
            raise self.fail(*problems[0])
        explicit = frozenset(
            f"{section}.{key}" for section, table in (("dmp", dmp), ("smoothing", smoothing), ("cost", cost))
            for key in table if f"{section}.{key}" in schema.METHOD_KEYS
        )
        return dict(
            name=name, dimension=dimension, start=start, goal=goal, duration=duration, dt=dt,
            formula_text=formula_text, regions=regions, obstacles=tuple(obstacles),
            end_effector_obstacles=tuple(ee_obstacles),
            human_workspace=human_region, robot=robot, plane_height=plane_height,
            n_basis=n_basis, alpha_z=alpha_z, beta_z=beta_z, scaling=scaling,
            amplitude=amplitude, init=init, k1=k1, k2=k2, cost_mode=cost_mode, margin=margin,
            path_weight=path_weight, goal_weight=goal_weight, pibb=pibb, description=description, source=self.source,
            explicit=explicit, objects=objects,
        )

    def objects(self, value: Any, robot: str, dimension: int, regions: Mapping[str, Region],
                obstacles: Sequence[str]) -> dict[str, Any]:
        """The ``[objects]`` table: region names of the bottles and of the rack (UR5e, planar)."""
        if value is None:
            return {}
        table = self.table(value, "objects", schema.OBJECT_KEYS)
        if robot != "ur5e" or dimension != 2:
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
        problems = checks.objects_layout_problems(bottles, rack, regions, obstacles)
        if problems:
            raise self.fail(*problems[0])
        return {"bottles": tuple(bottles), "rack": rack}

    def pibb(self, pibb: dict[str, Any]) -> dict[str, Any]:
        """The ``[pibb]`` table, checked: integers are integers, bounds, and the lambdas together."""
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
        return pibb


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
