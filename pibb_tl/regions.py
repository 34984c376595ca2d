"""Region shapes with exact signed distance (SPEC sections 2 and 9).

A region is the set a named predicate refers to. Its robustness at a point is
minus the signed distance to its surface: positive inside, negative outside,
zero on the surface. Every shape works in 2-D and 3-D:

========  ==========================================  ==========================
shape     fields                                      2-D meaning
========  ==========================================  ==========================
sphere    ``center`` (D,), ``radius``                 circle
box       ``center`` (D,), ``half_size`` (D,)         axis-aligned rectangle
cylinder  ``center`` (D,), ``radius``, ``half_height``  circle (axis z is dropped)
========  ==========================================  ==========================

The signed distances are exact (not bounds), so ``dist(A) < 0.05`` means what
it says. Regions are frozen dataclasses whose array fields are tuples, so they
hash, compare and print like values.

Every shape also gives its outline, ``footprint()``: the closed polygon of its
section through the centre by a coordinate plane (the table plane x-y by
default). The figures, the point environment's frames and the MuJoCo scene
draw a region from it, its ``center`` and its ``half_extent``, never from the
shape's own fields. For these axis-aligned shapes the central section and the
projection on that plane are the same set.

A shape carries its own hooks, so that adding one is adding a class here and
its row in :data:`SHAPES`: the signed distance (the logic's predicate), the
footprint (the figures) and its collision geometry, ``solid()`` and
``prism(half_height)`` (a MuJoCo geom type name and size, which
:mod:`pibb_tl.envs.task_geoms` builds). A name not in :data:`SHAPES` is an error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np

from pibb_tl import validate as _validate
from pibb_tl.errors import PibbTlError

__all__ = ["Region", "RegionFieldError", "Sphere", "Box", "Cylinder", "region_from_dict", "SHAPES"]

#: Vertices of a round outline drawn by :meth:`Region.footprint` unless told otherwise.
FOOTPRINT_VERTICES = 64

class RegionFieldError(PibbTlError):
    """A malformed region table (:func:`region_from_dict`).

    Attributes
    ----------
    field : str or None
        The table's field at fault (``"radius"``, ``"half_size"``...), or None
        when the table as a whole is (not a table, no shape).
    """

    def __init__(self, message: str, field: str | None = None) -> None:
        self.field = field
        super().__init__(message)


# Validator names that are not a field's own name.
_FIELD_OF = {"every half_size entry": "half_size"}


@runtime_checkable
class Region(Protocol):
    """What the logic and the environments need from a region."""

    @property
    def dimension(self) -> int:
        """Number of coordinates, 2 or 3."""

    @property
    def center(self) -> tuple[float, ...]:
        """The centre (m), one coordinate per axis."""

    def footprint(self, n: int = FOOTPRINT_VERTICES, *, axes: tuple[int, int] = (0, 1)) -> np.ndarray:
        """The outline of the region's central section by the plane of ``axes``, a closed polygon (m, 2)."""

    def signed_distance(self, P: np.ndarray) -> np.ndarray:
        """Signed distance of points ``P`` of shape ``(..., D)``; negative inside."""

    @property
    def inradius(self) -> float:
        """Radius of the largest ball inside the region (m): its size as a feature."""

    @property
    def half_extent(self) -> tuple[float, ...]:
        """Half the side lengths of the region's axis-aligned bounding box (m), one per axis."""

    def to_dict(self) -> dict:
        """The task-file (TOML) fields of the region."""

    def solid(self) -> tuple[str, tuple[float, ...]]:
        """The collision primitive of the region's own 3-D shape: a MuJoCo geom type name and its size (m)."""

    def prism(self, half_height: float) -> tuple[str, tuple[float, ...]]:
        """The primitive of the upright prism over the region's x-y section, ``half_height`` (m) tall either side."""


def _vector(value: Any, name: str) -> tuple[float, ...]:
    return tuple(_validate.vector(value, name).tolist())


def _positive(value: Any, name: str) -> float:
    return _validate.number(value, name, positive=True)


def _center(value: Any) -> tuple[float, ...]:
    center = _vector(value, "center")
    if len(center) not in (2, 3):
        raise _validate.InvalidValue("center", f"must have 2 or 3 coordinates; got {len(center)}")
    return center


def _points(P: Any, dim: int) -> np.ndarray:
    P = np.asarray(P, dtype=float)
    if P.ndim == 0 or P.shape[-1] != dim:
        raise ValueError(f"points must have shape (..., {dim}) for a {dim}-D region; got shape {P.shape}")
    return P


def _offset_norm(P: np.ndarray, center: tuple[float, ...], axes: int) -> np.ndarray:
    """``|P[..., :axes] - center[:axes]|``, one coordinate at a time.

    Per-coordinate arithmetic on (..., D) slices is several times faster than
    broadcasting against a length-2 or 3 last axis (tiny inner loops in numpy).
    """
    total = None
    for i in range(axes):
        d = P[..., i] - center[i]
        d *= d
        total = d if total is None else total + d
    return np.sqrt(total)


def _axes(axes: Any, dimension: int) -> tuple[int, int]:
    """Two distinct coordinate indices of a ``dimension``-D region."""
    try:
        a, b = (int(i) for i in axes)
    except (TypeError, ValueError):
        raise _validate.InvalidValue("axes", f"must be two coordinate indices; got {_validate.shorten(axes)}") from None
    if a == b or not (0 <= a < dimension and 0 <= b < dimension):
        raise _validate.InvalidValue(
            "axes", f"must be two distinct indices below {dimension} for a {dimension}-D region; got {axes!r}")
    return a, b


class _Shape:
    """What the three shapes share: the number of coordinates, the checked
    signed distance and the outline. A shape gives ``_signed_distance`` (on
    checked points) and ``_round_in`` (whether its section by a coordinate
    plane is a disc)."""

    @property
    def dimension(self) -> int:
        """Number of coordinates, 2 or 3."""
        return len(self.center)

    def signed_distance(self, P: np.ndarray) -> np.ndarray:
        """Exact signed distance of points ``P`` (see the class's formula); negative inside.

        Parameters
        ----------
        P : array_like, shape (..., D)
            Points, ``D`` the region's dimension.

        Returns
        -------
        ndarray, shape (...)

        Raises
        ------
        ValueError
            ``P``'s last axis is not of length ``D``.
        """
        return self._signed_distance(_points(P, self.dimension))

    def footprint(self, n: int = FOOTPRINT_VERTICES, *, axes: tuple[int, int] = (0, 1)) -> np.ndarray:
        """The outline of the region's section through its centre by the plane of ``axes``.

        A disc's outline is the regular ``n``-gon inscribed in its circle
        (vertex 0 on the first axis, counter-clockwise), a rectangle's its
        four corners (counter-clockwise from the lower left). For these
        axis-aligned shapes the section equals the projection on the plane.

        Parameters
        ----------
        n : int, default 64
            Vertices of a round outline, at least 3 (a rectangle has 4 whatever ``n``).
        axes : (int, int), default (0, 1)
            The plane's two coordinates: the table plane x-y by default,
            ``(0, 2)`` and ``(1, 2)`` for the side views of a 3-D region.

        Returns
        -------
        ndarray, shape (m, 2)
            The vertices in metres, the first repeated at the end (``m = n + 1``
            for a disc, 5 for a rectangle).

        Raises
        ------
        InvalidValue
            ``n`` is not an integer of at least 3, or ``axes`` are not two
            distinct coordinates of the region.
        """
        n = _validate.integer(n, "n", minimum=3)
        a, b = _axes(axes, self.dimension)
        half = self.half_extent
        if self._round_in(a, b):
            angle = 2.0 * np.pi * np.arange(n) / n
            outline = half[a] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        else:
            outline = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * (half[a], half[b])
        outline += (self.center[a], self.center[b])
        return np.concatenate([outline, outline[:1]])


@dataclass(frozen=True)
class Sphere(_Shape):
    """Ball (a disc in 2-D): ``sd(p) = |p - c| - r``.

    Parameters
    ----------
    center : array_like, shape (D,)
        Centre ``c``, ``D`` = 2 or 3.
    radius : float
        Radius ``r > 0``.
    """

    center: tuple[float, ...]
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _center(self.center))
        object.__setattr__(self, "radius", _positive(self.radius, "radius"))

    def _signed_distance(self, P: np.ndarray) -> np.ndarray:
        return _offset_norm(P, self.center, self.dimension) - self.radius

    def _round_in(self, a: int, b: int) -> bool:
        return True

    @property
    def inradius(self) -> float:
        """The radius (m)."""
        return self.radius

    @property
    def half_extent(self) -> tuple[float, ...]:
        """``(r,) * D`` (m)."""
        return (self.radius,) * self.dimension

    def to_dict(self) -> dict:
        """Task-file fields: shape, center, radius."""
        return {"shape": "sphere", "center": list(self.center), "radius": self.radius}

    def solid(self) -> tuple[str, tuple[float, ...]]:
        """``("sphere", (radius,))``."""
        return "sphere", self.half_extent[:1]

    def prism(self, half_height: float) -> tuple[str, tuple[float, ...]]:
        """A cylinder over the disc: ``("cylinder", (radius, half_height))``."""
        return "cylinder", (self.half_extent[0], half_height)


@dataclass(frozen=True)
class Box(_Shape):
    """Axis-aligned box (a rectangle in 2-D) with exact signed distance.

    With ``q = |p - c| - h`` (componentwise),

    .. math:: sd(p) = \\| \\max(q, 0) \\|_2 + \\min(\\max_i q_i, 0)

    i.e. the Euclidean distance to the box outside and minus the distance to
    the nearest face inside.

    Parameters
    ----------
    center : array_like, shape (D,)
    half_size : array_like, shape (D,)
        Half the edge lengths ``h``, all positive.
    """

    center: tuple[float, ...]
    half_size: tuple[float, ...]

    def __post_init__(self) -> None:
        center = _center(self.center)
        half = _vector(self.half_size, "half_size")
        if len(half) != len(center):
            raise _validate.InvalidValue(
                "half_size", f"must have {len(center)} entries (one per coordinate of center); got {self.half_size!r}")
        for h in half:
            _positive(h, "every half_size entry")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "half_size", half)

    def _round_in(self, a: int, b: int) -> bool:
        return False

    def _signed_distance(self, P: np.ndarray) -> np.ndarray:
        # q_i = |p_i - c_i| - h_i, one coordinate at a time (see _offset_norm).
        outside = None
        inside = None
        for i in range(self.dimension):
            q = np.abs(P[..., i] - self.center[i]) - self.half_size[i]
            inside = q if inside is None else np.maximum(inside, q)
            q = np.maximum(q, 0.0)
            q *= q
            outside = q if outside is None else outside + q
        return np.sqrt(outside) + np.minimum(inside, 0.0)

    @property
    def inradius(self) -> float:
        """The smallest half size (m)."""
        return min(self.half_size)

    @property
    def half_extent(self) -> tuple[float, ...]:
        """The half sizes (m)."""
        return self.half_size

    def to_dict(self) -> dict:
        """Task-file fields: shape, center, half_size."""
        return {"shape": "box", "center": list(self.center), "half_size": list(self.half_size)}

    def solid(self) -> tuple[str, tuple[float, ...]]:
        """``("box", half_extent)``."""
        return "box", self.half_extent

    def prism(self, half_height: float) -> tuple[str, tuple[float, ...]]:
        """``("box", (hx, hy, half_height))``."""
        hx, hy = self.half_extent[:2]
        return "box", (hx, hy, half_height)


@dataclass(frozen=True)
class Cylinder(_Shape):
    """Capped cylinder with axis z (a disc in 2-D), exact signed distance.

    With radial excess ``d_r = |p_xy - c_xy| - r`` and axial excess
    ``d_z = |p_z - c_z| - h``,

    .. math:: sd(p) = \\sqrt{\\max(d_r,0)^2 + \\max(d_z,0)^2} + \\min(\\max(d_r, d_z), 0)

    In 2-D the axis is out of the plane, so ``sd(p) = d_r`` and
    ``half_height`` is optional (kept for the MuJoCo scene).

    Parameters
    ----------
    center : array_like, shape (D,)
    radius : float
    half_height : float or None
        Half the length along z; required in 3-D.
    """

    center: tuple[float, ...]
    radius: float
    half_height: float | None = None

    def __post_init__(self) -> None:
        center = _center(self.center)
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "radius", _positive(self.radius, "radius"))
        if self.half_height is None:
            if len(center) == 3:
                raise _validate.InvalidValue("half_height", "", "a 3-D cylinder needs half_height (its axis is z)")
        else:
            object.__setattr__(self, "half_height", _positive(self.half_height, "half_height"))

    def _round_in(self, a: int, b: int) -> bool:
        return {a, b} == {0, 1}  # seen along its axis z

    def _signed_distance(self, P: np.ndarray) -> np.ndarray:
        d_r = _offset_norm(P, self.center, 2) - self.radius
        if self.dimension == 2:
            return d_r
        d_z = np.abs(P[..., 2] - self.center[2]) - self.half_height
        outside = np.hypot(np.maximum(d_r, 0.0), np.maximum(d_z, 0.0))
        return outside + np.minimum(np.maximum(d_r, d_z), 0.0)

    @property
    def inradius(self) -> float:
        """The radius, or the half height if smaller (3-D) (m)."""
        if self.dimension == 2 or self.half_height is None:
            return self.radius
        return min(self.radius, self.half_height)

    @property
    def half_extent(self) -> tuple[float, ...]:
        """``(r, r)``, and the half height along z in 3-D (m)."""
        return (self.radius, self.radius) if self.dimension == 2 else (self.radius, self.radius, self.half_height)

    def to_dict(self) -> dict:
        """Task-file fields: shape, center, radius and (if set) half_height."""
        d: dict = {"shape": "cylinder", "center": list(self.center), "radius": self.radius}
        if self.half_height is not None:
            d["half_height"] = self.half_height
        return d

    def solid(self) -> tuple[str, tuple[float, ...]]:
        """``("cylinder", (radius, half height))``, axis along z."""
        half = self.half_extent
        return "cylinder", (half[0], half[2])

    def prism(self, half_height: float) -> tuple[str, tuple[float, ...]]:
        """``("cylinder", (radius, half_height))``."""
        return "cylinder", (self.half_extent[0], half_height)


#: shape name -> (class, required fields, optional fields)
SHAPES: dict[str, tuple[type, tuple[str, ...], tuple[str, ...]]] = {
    "sphere": (Sphere, ("center", "radius"), ()),
    "box": (Box, ("center", "half_size"), ()),
    "cylinder": (Cylinder, ("center", "radius"), ("half_height",)),
}


def region_from_dict(d: Mapping[str, Any], *, where: str, dimension: int | None = None) -> Region:
    """Build a region from its task-file fields.

    The fields are checked in the order that blames the one at fault: the
    shape, then fields the shape does not take (a box given ``radius`` names
    ``radius``, not the missing ``half_size``), then missing ones, then, with
    ``dimension``, the number of coordinates of ``center`` (a 2-entry centre
    in a 3-D task names ``center``, not a ``half_size`` of 3 entries), then
    the values.

    Parameters
    ----------
    d : mapping
        ``{"shape": ..., "center": [...], ...}`` as in a ``[regions.NAME]`` table.
    where : str
        Where the table came from (e.g. ``"task case2: regions.A"``); every
        error message starts with it.
    dimension : int, optional
        The task's dimension (2 or 3): ``center`` must have that many
        coordinates. Without it, the centre decides the region's dimension.

    Returns
    -------
    Region
        A :class:`Sphere`, :class:`Box` or :class:`Cylinder`.

    Raises
    ------
    RegionFieldError
        Unknown shape, missing or unknown field, a centre of another
        dimension, or a bad value (a ``ValueError``; its ``field`` names the
        field at fault).
    """
    if not isinstance(d, Mapping):
        raise RegionFieldError(f"{where}: a region must be a table of fields; got {_validate.shorten(d)}")
    if "shape" not in d:
        raise RegionFieldError(f"{where}: missing field 'shape' (one of: sphere, box, cylinder)")
    shape = d["shape"]
    if not isinstance(shape, str) or shape not in SHAPES:
        raise RegionFieldError(
            f"{where}: unknown shape {_validate.shorten(shape)} (expected one of: sphere, box, cylinder)", "shape")
    cls, required, optional = SHAPES[shape]
    allowed = ("shape",) + required + optional
    for name in d:
        if name not in allowed:
            raise RegionFieldError(
                f"{where}: unknown field {_validate.shorten(name)} for shape {shape!r} "
                f"(allowed: {', '.join(allowed)})",
                str(name),
            )
    for name in required:
        if name not in d:
            raise RegionFieldError(f"{where}: missing field {name!r} for shape {shape!r}", name)
    try:
        if dimension is not None:
            n = len(_center(d["center"]))
            if n != dimension:
                raise RegionFieldError(f"{where}: center has {n} coordinates but the task has dimension {dimension}",
                                       "center")
        return cls(**{k: d[k] for k in required + optional if k in d})
    except RegionFieldError:
        raise
    except ValueError as exc:
        name = getattr(exc, "name", None)
        field = _FIELD_OF.get(name, name) if name in allowed or name in _FIELD_OF else None
        raise RegionFieldError(f"{where}: {exc}", field) from None
