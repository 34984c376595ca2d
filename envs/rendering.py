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

__all__ = [
    "DEFAULT_CAMERA",
    "DEFAULT_TRAIL_RGBA",
    "DEFAULT_TRAIL_WIDTH",
    "PRESETS",
    "make_renderer",
    "render_frame",
]

#: Camera of the base scene that frames the task area.
DEFAULT_CAMERA = "task_cam"
#: Renderer presets, see the module docstring.
PRESETS = ("fast", "pretty")
#: Trail colour: near-black reads well on the table and over translucent regions.
DEFAULT_TRAIL_RGBA = (0.05, 0.05, 0.05, 1.0)
#: Trail capsule radius in metres.
DEFAULT_TRAIL_WIDTH = 0.004

# Geom name prefixes whose bare names are drawn as labels (see
# pibb_tl.envs.scene: region/<name>, obstacle/<name>).
_LABEL_PREFIXES = ("region/", "obstacle/")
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
    """Creates an offscreen renderer for `model` with a quality preset.

    Args:
      model: the compiled model (for instance from
        `pibb_tl.envs.scene.build_model`). It is left unchanged.
      width: image width in pixels.
      height: image height in pixels.
      preset: ``"fast"`` (no MSAA, shadows or reflections; the default) or
        ``"pretty"`` (MuJoCo's defaults).

    Returns:
      A `mujoco.Renderer`. Close it with `renderer.close()` when done.

    Raises:
      ValueError: on an unknown preset, a non-positive size, or a size larger
        than the model's offscreen buffer.
    """
    if preset not in PRESETS:
        raise ValueError(_BAD_PRESET.format(PRESETS, preset))
    if int(width) != width or int(height) != height or width <= 0 or height <= 0:
        raise ValueError(_BAD_SIZE.format(width, height))
    width, height = int(width), int(height)
    offwidth, offheight = model.vis.global_.offwidth, model.vis.global_.offheight
    if width > offwidth or height > offheight:
        raise ValueError(_TOO_LARGE.format(width, height, offwidth, offheight))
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
    """Renders one RGB frame of `data`, with an optional trail and labels.

    Args:
      renderer: from `make_renderer` (any `mujoco.Renderer` works).
      data: the state to draw (its model must be the renderer's).
      camera: camera name or id; ``"task_cam"`` frames the task area.
      trail: optional points (N, 3) in world coordinates, drawn as capsules
        between consecutive points (for instance the end-effector path so
        far). Segments beyond the scene's free geom slots (`maxgeom`) are
        dropped, the first ones kept.
      trail_rgba: trail colour.
      trail_width: trail capsule radius in metres.
      labels: draw the names of regions and obstacles (the geoms named
        ``region/<name>`` and ``obstacle/<name>``) as text labels.
      scene_option: optional `mujoco.MjvOption` (geom groups, frames, ...).

    Returns:
      The image, an array (height, width, 3) of uint8.

    Raises:
      ValueError: on a bad trail or colour, or an unknown camera.
    """
    points = None
    if trail is not None:
        points = np.asarray(trail, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or not np.isfinite(points).all():
            raise ValueError(_BAD_TRAIL.format(points.shape))
    rgba = np.asarray(trail_rgba, dtype=np.float32)
    if rgba.shape != (4,) or not ((rgba >= 0) & (rgba <= 1)).all():
        raise ValueError(_BAD_RGBA.format(trail_rgba))

    renderer.update_scene(data, camera=camera, scene_option=scene_option)
    scene = renderer.scene
    if labels:
        _add_labels(renderer.model, scene)
    if points is not None and len(points) >= 2:
        _add_trail(scene, points, rgba, float(trail_width))
    return renderer.render()


def _add_labels(model: mujoco.MjModel, scene: mujoco.MjvScene) -> None:
    """Writes the bare region/obstacle names into their scene geoms' labels.

    mjr_render draws a scene geom's non-empty `label` at its position, so only
    the task geometry is labelled, and with its task name (``A``, not
    ``region/A``).
    """
    geom_type = int(mujoco.mjtObj.mjOBJ_GEOM)
    for i in range(scene.ngeom):
        geom = scene.geoms[i]
        if geom.objtype != geom_type:
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom.objid) or ""
        for prefix in _LABEL_PREFIXES:
            if name.startswith(prefix):
                geom.label = name[len(prefix) :]
                break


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
