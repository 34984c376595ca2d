"""Offscreen rendering of the UR5e scenes: renderer presets, trails, labels.

Headless backend. MuJoCo picks its OpenGL backend once, when `mujoco` is first
imported, from the environment variable ``MUJOCO_GL`` (unset means GLFW, which
needs a display). This module therefore does
``os.environ.setdefault("MUJOCO_GL", "egl")`` *before* importing mujoco: on a
machine without a display (CI, clusters, these CPU boxes) EGL renders through
Mesa's llvmpipe on the CPU, or through the GPU driver where there is one. A
value the user set (``glfw``, ``osmesa``, ...) is kept. If mujoco was imported
earlier without ``MUJOCO_GL`` and there is no display, `make_renderer` falls
back to MuJoCo's EGL context class (it would otherwise fail to open a GLFW
window); set ``MUJOCO_GL=egl`` in the environment to avoid relying on that.

Presets (`make_renderer(..., preset=...)`):

* ``"fast"`` (the default, for headless CPU rendering): no multisampling, no
  shadows, no reflections. Multisampling and the 4096x4096 shadow map are what
  make llvmpipe slow: measured here 3.8 frames/s at 640x480 with MuJoCo's
  defaults against more than 30 frames/s with this preset
  (`benchmarks/bench_render.py`).
* ``"pretty"``: MuJoCo's defaults as the scene sets them (4x MSAA, shadows,
  reflections), for figures and videos when time does not matter.

The quality settings are read from `model.vis.quality` when the renderer's GL
context is made, so the preset sets them for that moment and restores them:
the model is left as it was. Scene flags (shadows, reflections) live in the
renderer's `MjvScene` and stay set for its lifetime.

Renderers hold an OpenGL context and GPU/CPU buffers: close them explicitly
with `renderer.close()` (or use them as a context manager, ``with
make_renderer(model) as renderer: ...``) rather than waiting for the garbage
collector, which may run in another thread or never before exit.

Do not fork a process that has created a renderer and render in the child:
the GL context does not survive a fork; use the ``spawn`` or ``forkserver``
start method for worker processes.
"""

from __future__ import annotations

import os
import platform

# Must precede the first `import mujoco` of the process to take effect (see the
# module docstring).
os.environ.setdefault("MUJOCO_GL", "egl")

from collections.abc import Sequence  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from pibb_tl import palette  # noqa: E402
from pibb_tl.errors import PibbTlError  # noqa: E402

from pibb_tl.envs.task_geoms import OBSTACLE_PREFIX, REGION_PREFIX, START_MARKER  # noqa: E402

__all__ = [
    "DEFAULT_CAMERA",
    "DEFAULT_TRAIL_RGBA",
    "DEFAULT_TRAIL_WIDTH",
    "PRESETS",
    "make_renderer",
    "label_anchors",
    "place_labels",
    "render_frame",
]

#: Camera of the base scene that frames the task area.
DEFAULT_CAMERA = "task_cam"
#: Renderer presets, see the module docstring.
PRESETS = ("fast", "pretty")
#: Trail colour (the palette's path colour): near-black reads well on the
#: table and over translucent regions.
DEFAULT_TRAIL_RGBA = palette.PATH.rgba()
#: Trail capsule radius in metres.
DEFAULT_TRAIL_WIDTH = 0.004

# Geom name prefixes whose bare names are drawn as labels (region/<name>,
# obstacle/<name>), and the start marker (see pibb_tl.envs.task_geoms).
_LABEL_PREFIXES = (REGION_PREFIX, OBSTACLE_PREFIX)
# A label's point above the thing it names (m), and the pixels its text
# covers at the renderer's font (measured: 17 px a character, 15 px tall,
# drawn from 2 px right and 8 px above the point), with room to spare.
_LABEL_LIFT = 0.035
_LABEL_CHAR = 18.0
_LABEL_HEIGHT = 26.0
_LABEL_PAD = 3.0
_LABEL_RISES = 60
# Scene flags that the fast preset turns off.
_FAST_OFF_FLAGS = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION)

# Error messages.
_BAD_PRESET = "preset must be one of {}, got {!r}"
_BAD_SIZE = "width and height must be positive integers, got {}x{}"
_TOO_LARGE = (
    "a {}x{} render exceeds the model's offscreen buffer {}x{}; "
    "raise <visual><global offwidth=... offheight=.../> in the scene"
)
_BAD_TRAIL = "trail must be an array of shape (N, 3) with finite values, got shape {}"
_BAD_RGBA = "trail_rgba must be 4 numbers in [0, 1], got {!r}"


def make_renderer(
    model: mujoco.MjModel,
    width: int = 640,
    height: int = 480,
    preset: str = "fast",
) -> mujoco.Renderer:
    """Creates an offscreen renderer for ``model`` with a quality preset.

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled model (for instance from
        `pibb_tl.envs.scene.build_model`). It is left unchanged.
    width, height : int, default 640, 480
        Image size in pixels.
    preset : {"fast", "pretty"}, default "fast"
        ``"fast"``: no MSAA, shadows or reflections; ``"pretty"``: MuJoCo's
        defaults.

    Returns
    -------
    mujoco.Renderer
        Close it with ``renderer.close()`` when done.

    Raises
    ------
    PibbTlError
        An unknown preset, a non-positive size, or a size larger than the
        model's offscreen buffer (a ``ValueError``).
    """
    if preset not in PRESETS:
        raise PibbTlError(_BAD_PRESET.format(PRESETS, preset))
    if int(width) != width or int(height) != height or width <= 0 or height <= 0:
        raise PibbTlError(_BAD_SIZE.format(width, height))
    width, height = int(width), int(height)
    offwidth, offheight = model.vis.global_.offwidth, model.vis.global_.offheight
    if width > offwidth or height > offheight:
        raise PibbTlError(_TOO_LARGE.format(width, height, offwidth, offheight))
    _headless_fallback()

    quality = model.vis.quality
    saved = (quality.offsamples, quality.shadowsize)
    if preset == "fast":
        # Read by mjr_makeContext inside Renderer(): no multisample buffer, no
        # shadow map texture at all.
        quality.offsamples = 0
        quality.shadowsize = 0
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    finally:
        quality.offsamples, quality.shadowsize = saved
    if preset == "fast":
        for flag in _FAST_OFF_FLAGS:
            renderer.scene.flags[flag] = False
    return renderer


def render_frame(
    renderer: mujoco.Renderer,
    data: mujoco.MjData,
    *,
    camera: str | int = DEFAULT_CAMERA,
    trail: np.ndarray | Sequence[Sequence[float]] | None = None,
    trail_rgba: Sequence[float] = DEFAULT_TRAIL_RGBA,
    trail_width: float = DEFAULT_TRAIL_WIDTH,
    labels: bool = True,
    scene_option: mujoco.MjvOption | None = None,
) -> np.ndarray:
    """Renders one RGB frame of ``data``, with an optional trail and labels.

    Parameters
    ----------
    renderer : mujoco.Renderer
        From `make_renderer` (any `mujoco.Renderer` works).
    data : mujoco.MjData
        The state to draw (its model must be the renderer's).
    camera : str or int, default "task_cam"
        Camera name or id; ``"task_cam"`` frames the task area.
    trail : array_like, shape (N, 3), optional
        Points in world coordinates, drawn as capsules between consecutive
        points (for instance the end-effector path so far). Segments beyond
        the scene's free geom slots (``maxgeom``) are dropped, the first
        ones kept.
    trail_rgba : 4 floats in [0, 1], default :data:`DEFAULT_TRAIL_RGBA`
        Trail colour.
    trail_width : float, default :data:`DEFAULT_TRAIL_WIDTH`
        Trail capsule radius in metres.
    labels : bool, default True
        Draw the names of regions and obstacles (the geoms named
        ``region/<name>`` and ``obstacle/<name>``) and S as text labels.
    scene_option : mujoco.MjvOption, optional
        Geom groups, frames, ...

    Returns
    -------
    ndarray, shape (height, width, 3), uint8
        The image.

    Raises
    ------
    PibbTlError
        A bad trail or colour (a ``ValueError``).
    ValueError
        An unknown camera (MuJoCo's).
    """
    points = None
    if trail is not None:
        points = np.asarray(trail, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or not np.isfinite(points).all():
            raise PibbTlError(_BAD_TRAIL.format(points.shape))
    rgba = np.asarray(trail_rgba, dtype=np.float32)
    if rgba.shape != (4,) or not ((rgba >= 0) & (rgba <= 1)).all():
        raise PibbTlError(_BAD_RGBA.format(trail_rgba))

    renderer.update_scene(data, camera=camera, scene_option=scene_option)
    scene = renderer.scene
    if labels:
        _add_labels(renderer.model, data, scene, renderer.width, renderer.height)
    if points is not None and len(points) >= 2:
        _add_trail(scene, points, rgba, float(trail_width))
    return renderer.render()


def label_anchors(model: mujoco.MjModel, data: mujoco.MjData) -> list[tuple[str, np.ndarray]]:
    """Where each task label goes before it is kept apart from the others.

    A region's label sits just above its disc (a planar region) or its top
    (a 3-D region), an obstacle's above its top, S's above the start dot: the
    labels of the tall column and of a region next to it are at different
    heights, and each names the thing right under it.

    Parameters
    ----------
    model : mujoco.MjModel
        A task scene (`pibb_tl.envs.scene.build_model`).
    data : mujoco.MjData
        Its state, after ``mj_forward`` (the geoms' world positions).

    Returns
    -------
    list of (str, ndarray (3,))
        The label text and its anchor point in world coordinates, in geom order.
    """
    out: list[tuple[str, np.ndarray]] = []
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if name == START_MARKER:
            text = "S"
        elif name.startswith(_LABEL_PREFIXES):
            text = name.split("/", 1)[1]
        else:
            continue
        # The geom's half height: the z half-size of its local bounding box
        # (the task's geoms stand upright), whatever its primitive.
        half = model.geom_aabb[g, 5]
        out.append((text, data.geom_xpos[g] + [0.0, 0.0, half + _LABEL_LIFT]))
    return out


def _project(scene: mujoco.MjvScene, points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel coordinates (N, 2) (x right, y down) of world points (N, 3) in the scene's camera."""
    left, right_eye = scene.camera[0], scene.camera[1]
    pos = (np.asarray(left.pos) + np.asarray(right_eye.pos)) / 2.0
    forward, up = np.asarray(left.forward), np.asarray(left.up)
    side = np.cross(forward, up)
    v = np.atleast_2d(points) - pos
    x, y, z = v @ side, v @ up, v @ forward
    if not left.orthographic:
        z = np.maximum(z, 1e-9)
        x, y = x * left.frustum_near / z, y * left.frustum_near / z
    half_h = (left.frustum_top - left.frustum_bottom) / 2.0
    half_w = left.frustum_width or half_h * width / height
    u = (x - left.frustum_center) / half_w
    w = (y - (left.frustum_top + left.frustum_bottom) / 2.0) / half_h
    return np.c_[(u + 1.0) / 2.0 * width, (1.0 - w) / 2.0 * height]


def _label_box(pixel: np.ndarray, text: str) -> tuple[float, float, float, float]:
    """The pixels a label covers (x0, y0, x1, y1): MuJoCo writes it right of and above its point."""
    x, y = pixel
    return (x, y - _LABEL_HEIGHT, x + _LABEL_CHAR * len(text) + 4.0, y)


def _overlap(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    pad = _LABEL_PAD
    return a[0] < b[2] + pad and b[0] < a[2] + pad and a[1] < b[3] + pad and b[1] < a[3] + pad


def place_labels(scene: mujoco.MjvScene, anchors: Sequence[tuple[str, np.ndarray]], width: int,
                 height: int) -> list[tuple[str, np.ndarray]]:
    """Moves labels up the image, in order, until none overlaps another.

    Each label starts at its anchor (:func:`label_anchors`); one that would
    cover a label already placed rises along the camera's up direction in
    1 cm steps (at most 0.6 m) until it is clear.

    Parameters
    ----------
    scene : mujoco.MjvScene
        The renderer's scene after ``update_scene`` (its camera).
    anchors : sequence of (str, array_like (3,))
        Texts and their starting points, in the order they are placed.
    width, height : int
        The image size in pixels.

    Returns
    -------
    list of (str, ndarray (3,))
        Each text and the point where it is drawn.
    """
    up = np.asarray(scene.camera[0].up, dtype=float)
    rises = 0.01 * np.arange(_LABEL_RISES)[:, None] * up  # the candidate points of a label, lowest first
    placed: list[tuple[str, np.ndarray]] = []
    boxes: list[tuple[float, ...]] = []
    for text, anchor in anchors:
        candidates = np.asarray(anchor, dtype=float) + rises
        pixels = _project(scene, candidates, width, height)
        k = 0
        for k, pixel in enumerate(pixels):
            box = _label_box(pixel, text)
            if not any(_overlap(box, other) for other in boxes):
                break
        placed.append((text, candidates[k]))
        boxes.append(_label_box(pixels[k], text))
    return placed


def _add_labels(model: mujoco.MjModel, data: mujoco.MjData, scene: mujoco.MjvScene, width: int,
                height: int) -> None:
    """Adds the task's labels (regions, obstacles, S) as text-only decoration, kept apart.

    The bare names (``A``, not the geom name ``region/A``): MuJoCo's own
    label option would print every geom's full name.
    """
    identity = np.eye(3).flatten()
    zero = np.zeros(3)
    rgba = np.ones(4, dtype=np.float32)
    for text, point in place_labels(scene, label_anchors(model, data), width, height):
        if scene.ngeom >= scene.maxgeom:
            break
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LABEL, zero, point, identity, rgba)
        geom.label = text
        geom.category = int(mujoco.mjtCatBit.mjCAT_DECOR)
        scene.ngeom += 1


def _add_trail(scene: mujoco.MjvScene, points: np.ndarray, rgba: np.ndarray, width: float) -> None:
    """Appends capsules between consecutive points, within maxgeom."""
    identity = np.eye(3).flatten()
    zero = np.zeros(3)
    for start, end in zip(points[:-1], points[1:]):
        if scene.ngeom >= scene.maxgeom:
            break
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, zero, zero, identity, rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, width, start, end)
        # Decoration: not selectable, not part of the model.
        geom.category = int(mujoco.mjtCatBit.mjCAT_DECOR)
        scene.ngeom += 1


def _headless_fallback() -> None:
    """Switches MuJoCo's GL context class to EGL when GLFW cannot work.

    Only when mujoco was imported before this module without MUJOCO_GL (so it
    chose GLFW), on Linux, with no display to open a window on.
    """
    if platform.system() != "Linux" or os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return
    try:
        from mujoco.rendering.classic import gl_context  # the module Renderer reads
    except ImportError:
        return
    chosen = getattr(gl_context, "_MUJOCO_GL", None)
    if chosen not in ("", "glfw"):
        return
    try:
        from mujoco.egl import GLContext as EGLContext
    except ImportError:
        return
    gl_context.GLContext = EGLContext
