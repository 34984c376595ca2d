"""Rendering throughput of the UR5e scene through EGL, fast vs pretty preset.

Run:  python benchmarks/bench_render.py [--frames N] [--width W] [--height H]

Renders the task-area camera with the arm moving and a 100-point trail (what
an episode video draws) and prints a markdown table of frames per second.
Target: at least 30 frames/s at 640x480 with the fast preset on 2 CPU cores
(Mesa llvmpipe).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from typing import Any  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from pibb_tl.envs import rendering, scene  # noqa: E402

TARGET_FPS = 30.0


class _Region:
    def __init__(self, fields: dict[str, Any]) -> None:
        self._fields = fields

    def to_dict(self) -> dict[str, Any]:
        return dict(self._fields)


class _BenchTask:
    """A reagent-like planar task: three regions, one obstacle, a workspace."""

    dimension = 2
    plane_height = 0.2
    regions = {
        "A": _Region({"shape": "sphere", "center": [0.35, 0.25], "radius": 0.06}),
        "B": _Region({"shape": "sphere", "center": [0.55, -0.3], "radius": 0.06}),
        "G": _Region({"shape": "sphere", "center": [0.7, 0.05], "radius": 0.05}),
        "O": _Region({"shape": "sphere", "center": [0.5, 0.0], "radius": 0.08}),
    }
    obstacles = ("O",)
    human_workspace = _Region({"shape": "box", "center": [0.35, 0.3], "half_size": [0.2, 0.15]})


def measure(model: mujoco.MjModel, preset: str, frames: int, width: int, height: int) -> float:
    """Returns frames/s for `frames` renders after a short warm-up."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("ready").id)
    s = np.linspace(0.0, 1.0, 100)
    trail = np.c_[0.2 + 0.5 * s, 0.3 * np.sin(2 * np.pi * s), np.full_like(s, 0.2)]
    renderer = rendering.make_renderer(model, width, height, preset=preset)
    try:
        pan = model.joint("shoulder_pan_joint").id
        q0 = data.qpos[pan]
        for i in range(frames + 3):
            if i == 3:  # the first frames upload meshes and compile shaders
                start = time.perf_counter()
            data.qpos[pan] = q0 + 0.3 * np.sin(0.1 * i)
            mujoco.mj_kinematics(model, data)
            rendering.render_frame(renderer, data, trail=trail[: 2 + i % 99])
        return frames / (time.perf_counter() - start)
    finally:
        renderer.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--pretty-frames", type=int, default=10, help="pretty is slow on CPUs")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    args = parser.parse_args()

    model = scene.build_model(_BenchTask())
    fast = measure(model, "fast", args.frames, args.width, args.height)
    pretty = measure(model, "pretty", args.pretty_frames, args.width, args.height)
    status = "meets" if fast >= TARGET_FPS else "misses"
    print(
        f"Rendering {args.width}x{args.height}, MUJOCO_GL={os.environ['MUJOCO_GL']}, "
        f"mujoco {mujoco.__version__}, {os.cpu_count()} CPUs ({platform.machine()}), "
        f"{model.nmeshface} mesh faces\n"
    )
    print("| preset | frames/s | ms/frame |")
    print("|---|---:|---:|")
    print(f"| fast | {fast:.1f} | {1000 / fast:.1f} |")
    print(f"| pretty | {pretty:.1f} | {1000 / pretty:.1f} |")
    print(f"| ratio fast/pretty | {fast / pretty:.1f}x | |")
    print(f"\nfast preset {status} the target of {TARGET_FPS:.0f} frames/s")


if __name__ == "__main__":
    main()
