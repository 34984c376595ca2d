"""The kinematic point environment ``pibb_tl/PointDMP-v0`` (SPEC sections 5, 7, 9).

The DMP output *is* the trajectory: a point that follows the planned path
exactly (2-D or 3-D, the task's dimension). Everything else (action,
observation, reward, ``info``) is the shared one-step-episode contract of
:mod:`pibb_tl.envs.base`.

Rendering draws a top-down (x-y) view with numpy alone, no OpenGL: the
task's regions as translucent areas in their colours of :mod:`pibb_tl.palette`
(obstacles red), the start (dark ring) and goal (dark cross), the path so far
as a dark line and the point as a disc. For a 3-D task the regions are cut at
the height of their own centre.
"""

from __future__ import annotations

from typing import Any, Unpack

import numpy as np

from pibb_tl import validate as _validate, palette
from pibb_tl.envs.base import DMPEnvBase, EnvOptions, TaskLike

__all__ = ["PointDMPEnv"]

_BACKGROUND = np.array(palette.BACKGROUND.rgb255, np.uint8)
_MARKER = np.array(palette.MARKER.rgb255, np.uint8)
_PATH = np.array(palette.PATH.rgb255, np.uint8)
_POINT = np.array(palette.POINT.rgb255, np.uint8)
# Opacities of a region and of an obstacle over the background.
_REGION_ALPHA = 0.45
_OBSTACLE_ALPHA = 0.85


class PointDMPEnv(DMPEnvBase):
    """A point that executes the DMP trajectory exactly.

    ``info["trajectory"]`` is the ``(T, D)`` trajectory (identical to
    ``info["planned_trajectory"]``).

    Parameters
    ----------
    task : str, pathlib.Path or pibb_tl.task.Task, optional
        As :class:`~pibb_tl.envs.base.DMPEnvBase` (default ``"case2-prefer-b"``).
    margin : float, default 0.1
        Fraction of the drawn extent added around the task geometry, 0 to 10.
    **options
        ``theta_max``, ``render_mode``, ``width``, ``height``,
        ``render_fps``: see :class:`~pibb_tl.envs.base.DMPEnvBase`
        (``render_fps`` counts frames per second of trajectory time).
    """

    def __init__(self, task: TaskLike | None = None, *, margin: float = 0.1, **options: Unpack[EnvOptions]) -> None:
        super().__init__(task, **options)
        # A fraction of the drawn extent; beyond 10 the task is a dot in the frame.
        self._margin = _validate.number(margin, "margin", minimum=0.0, maximum=10.0)
        self._background: np.ndarray | None = None
        self._path: np.ndarray | None = None  # the last executed trajectory

    # ------------------------------------------------------------------ hooks
    def _reset_state(self) -> None:
        self._path = None

    def _execute(self, planned: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        self._path = planned
        self._background = None  # refit the view so that the whole path is in the frame
        if self.render_mode == "rgb_array_list":
            self._frames = [self._draw(planned, upto=int(t)) for t in self.frame_steps(len(planned))]
        return planned.copy(), {}

    def _render_current(self) -> np.ndarray:
        if self._path is None:
            start = np.asarray(self.task.start, float)[None]
            return self._draw(start, upto=0)
        return self._draw(self._path, upto=len(self._path) - 1)

    # ---------------------------------------------------------------- drawing
    def _frame_geometry(self) -> None:
        """World-to-pixel map (x right, y up) and the static background."""
        task = self.task
        pts = [np.asarray(task.start, float)[:2], np.asarray(task.goal, float)[:2]]
        for region in task.regions.values():
            c = np.asarray(region.center, float)[:2]
            r = np.asarray(region.half_extent, float)[:2]
            pts += [c - r, c + r]
        if self._path is not None:
            pts += list(np.asarray(self._path, float)[:, :2])
        P = np.array(pts)
        lo, hi = P.min(0), P.max(0)
        span = np.maximum(hi - lo, 1e-6)
        lo = lo - self._margin * span
        hi = hi + self._margin * span
        W, H = self.width, self.height
        scale = min(W / (hi[0] - lo[0]), H / (hi[1] - lo[1]))
        centre = 0.5 * (lo + hi)
        self._scale = scale
        self._offset = np.array([W / 2 - scale * centre[0], H / 2 + scale * centre[1]])

        # pixel centres in world coordinates
        u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
        world = np.stack([(u - self._offset[0]) / scale, (self._offset[1] - v) / scale], -1)
        img = np.broadcast_to(_BACKGROUND.astype(float), (H, W, 3)).copy()
        colours = palette.region_colours(task.regions, task.obstacles)
        for name, region in task.regions.items():
            if task.dimension == 3:
                q = np.concatenate([world, np.full((H, W, 1), float(region.center[2]))], -1)
            else:
                q = world
            inside = region.signed_distance(q) <= 0.0
            alpha = _OBSTACLE_ALPHA if name in task.obstacles else _REGION_ALPHA
            img[inside] = (1 - alpha) * img[inside] + alpha * np.array(colours[name].rgb255, float)
        bg = img.astype(np.uint8)
        self._background = bg
        s = self._to_px(np.asarray(task.start, float)[None])[0]
        g = self._to_px(np.asarray(task.goal, float)[None])[0]
        self._disc(bg, s, 6, _MARKER)
        self._disc(bg, s, 4, _BACKGROUND)
        for k in range(-6, 7):
            for p in (g + [k, k], g + [k, -k]):
                self._disc(bg, p, 1, _MARKER)

    def _to_px(self, P: np.ndarray) -> np.ndarray:
        """(N, >=2) world points -> (N, 2) pixel coordinates (column, row)."""
        return np.stack([self._offset[0] + self._scale * P[:, 0], self._offset[1] - self._scale * P[:, 1]], 1)

    def _disc(self, img: np.ndarray, c: np.ndarray, r: int, rgb: np.ndarray) -> None:
        """Paint a disc of radius ``r`` pixels centred at pixel ``c`` (clipped to the frame)."""
        H, W = img.shape[:2]
        if not np.all(np.isfinite(c)):
            return
        cx, cy = int(round(float(np.clip(c[0], -1e6, 1e6)))), int(round(float(np.clip(c[1], -1e6, 1e6))))
        x0, x1 = max(cx - r, 0), min(cx + r + 1, W)
        y0, y1 = max(cy - r, 0), min(cy + r + 1, H)
        if x0 >= x1 or y0 >= y1:
            return
        yy, xx = np.mgrid[y0:y1, x0:x1]
        mask = (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r
        img[y0:y1, x0:x1][mask] = rgb

    def _draw(self, Y: np.ndarray, upto: int) -> np.ndarray:
        """The frame of the path ``Y[: upto + 1]`` (a dark line) and the point at its end.

        Parameters
        ----------
        Y : numpy.ndarray, shape (T, D)
            The trajectory (m).
        upto : int
            The last sample drawn.

        Returns
        -------
        numpy.ndarray, shape (height, width, 3), uint8
        """
        if self._background is None:
            self._frame_geometry()
        assert self._background is not None
        img = self._background.copy()
        H, W = img.shape[:2]
        px = self._to_px(np.asarray(Y[: upto + 1], float))
        px = np.clip(px, -4.0 * max(W, H), 5.0 * max(W, H))  # wild trajectories stay drawable
        if len(px) > 1:
            seg = np.diff(px, axis=0)
            n = np.maximum(1, np.ceil(np.abs(seg).max(1)).astype(int))
            n = np.minimum(n, 4 * max(W, H))
            t = np.concatenate([np.arange(k) / k for k in n])
            start = np.repeat(px[:-1], n, axis=0)
            pts = start + np.repeat(seg, n, axis=0) * t[:, None]
            pts = np.rint(pts).astype(int)
            for dx in (0, 1):
                for dy in (0, 1):
                    c, r = pts[:, 0] + dx, pts[:, 1] + dy
                    ok = (c >= 0) & (c < W) & (r >= 0) & (r < H)
                    img[r[ok], c[ok]] = _PATH
        self._disc(img, px[-1], 5, _POINT)
        return img
