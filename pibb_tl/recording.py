"""Recording one episode of a task as a video (environment rendering + mp4)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from pibb_tl.task import Task, load_task

__all__ = ["Episode", "episode_frames", "record_video"]


class Episode(NamedTuple):
    """The frames of one rendered episode, its ``info`` and its frame rate (Hz)."""

    frames: list[np.ndarray]
    info: dict[str, Any]
    fps: int


def episode_frames(task: Task | str, theta: np.ndarray, **env_kwargs: Any) -> Episode:
    """Run ``theta`` once in the task's environment, rendering every frame.

    ``env_kwargs`` go to the environment constructor (for example
    ``width``, ``height``, ``render_preset``).
    """
    import gymnasium as gym

    import pibb_tl.envs  # noqa: F401 - registers the environments
    from pibb_tl.envs import env_id_for

    task = load_task(task)
    env = gym.make(env_id_for(task), task=task, render_mode="rgb_array_list", **env_kwargs)
    try:
        env.reset(seed=0)
        _, _, _, _, info = env.step(np.asarray(theta, dtype=env.action_space.dtype))
        frames = list(env.render())
        fps = int(env.metadata.get("render_fps", 30))
    finally:
        env.close()
    return Episode(frames, dict(info), fps)


def record_video(task: Task | str, theta: np.ndarray, path: str | Path, **env_kwargs: Any) -> Path:
    """Write an mp4 of one episode of ``theta``; returns the path written."""
    from pibb_tl import video

    episode = episode_frames(task, theta, **env_kwargs)
    return video.write(episode.frames, path, fps=episode.fps)
