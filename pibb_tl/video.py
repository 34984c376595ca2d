"""MP4 video writing with imageio + imageio-ffmpeg (H.264, yuv420p).

The files play in browsers, on phones and in slide software: H.264 in the
yuv420p pixel format is the combination every player decodes. yuv420p
subsamples colour in 2x2 blocks, so libx264 needs even widths and heights:
odd frames are padded by one replicated row or column (never scaled, so the
pixels are the rendered ones). imageio-ffmpeg ships its own ffmpeg binary;
nothing is downloaded.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Iterable
from os import PathLike

import numpy as np

from pibb_tl.files import atomic_path

__all__ = ["write"]

# Error messages.
_NO_FRAMES = "no frames to write to {}"
_BAD_FRAME = "frame {} must be an array (height, width, 3) of uint8 RGB, got shape {} and dtype {}"
_SIZE_CHANGED = "frame {} has size {}x{}, the first frame {}x{}: all frames must have the same size"
_BAD_FPS = "fps must be a positive finite number, got {!r}"
_BAD_SUFFIX = "path must end in .mp4, got {}"

# Constant-quality H.264: visually lossless for rendered scenes at small size.
_CRF = "18"


def write(frames: Iterable[np.ndarray], path: str | PathLike[str], fps: float = 30) -> pathlib.Path:
    """Writes RGB frames to an MP4 file (H.264, yuv420p).

    Parameters
    ----------
    frames : iterable of numpy.ndarray
        RGB images, each an array (height, width, 3) of uint8, all the
        same size (for instance the list from an env with
        ``render_mode="rgb_array_list"``). Odd sizes are padded to even.
    path : str or os.PathLike
        The output file, ending in ``.mp4``; missing parent folders are
        created, an existing file is replaced atomically (the video is
        encoded into a temporary beside it, :func:`pibb_tl.files.atomic_path`);
        a symbolic link there is refused.
    fps : float, default 30
        Frames per second of the video.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    ValueError
        On no frames, a frame that is not (H, W, 3) uint8, frames of
        different sizes, a bad fps or a path not ending in ``.mp4``.
    pibb_tl.files.OutputPathError
        A symbolic link at ``path``.
    """
    import imageio.v2 as imageio  # local: keeps `import pibb_tl` light

    out = pathlib.Path(path)
    if out.suffix.lower() != ".mp4":
        raise ValueError(_BAD_SUFFIX.format(out))
    try:
        fps_value = float(fps)
    except (TypeError, ValueError):
        raise ValueError(_BAD_FPS.format(fps)) from None
    if not math.isfinite(fps_value) or fps_value <= 0:
        raise ValueError(_BAD_FPS.format(fps))

    iterator = iter(frames)
    first = next(iterator, None)
    if first is None:
        raise ValueError(_NO_FRAMES.format(out))
    first = _check(first, 0)
    height, width = first.shape[:2]

    # Validate everything before the encoder starts, so that a bad frame does
    # not leave a truncated file (or new folders) behind.
    checked = [first]
    for index, frame in enumerate(iterator, start=1):
        frame = _check(frame, index)
        if frame.shape[:2] != (height, width):
            raise ValueError(_SIZE_CHANGED.format(index, frame.shape[1], frame.shape[0], width, height))
        checked.append(frame)

    out.parent.mkdir(parents=True, exist_ok=True)
    # Into a temporary beside the target, then os.replace: a failed or killed
    # encode leaves the previous file, and a link at the target is refused.
    with atomic_path(out, suffix=out.suffix) as tmp:
        _encode(imageio, checked, tmp, fps_value)
    return out


def _encode(imageio, frames: list[np.ndarray], path: pathlib.Path, fps_value: float) -> None:
    writer = imageio.get_writer(
        str(path),
        format="FFMPEG",
        mode="I",
        fps=fps_value,
        codec="libx264",
        pixelformat="yuv420p",
        # Padding is done here (replicating the edge); stop imageio from
        # rescaling to multiples of 16.
        macro_block_size=1,
        output_params=["-crf", _CRF],
        ffmpeg_log_level="error",
    )
    try:
        for frame in frames:
            writer.append_data(_pad_even(frame))
    finally:
        writer.close()


def _check(frame: np.ndarray, index: int) -> np.ndarray:
    array = np.asarray(frame)
    if array.ndim != 3 or array.shape[2] != 3 or array.dtype != np.uint8 or 0 in array.shape:
        raise ValueError(_BAD_FRAME.format(index, array.shape, array.dtype))
    return array


def _pad_even(frame: np.ndarray) -> np.ndarray:
    height, width = frame.shape[:2]
    pad_h, pad_w = height % 2, width % 2
    if pad_h or pad_w:
        frame = np.pad(frame, ((0, pad_h), (0, pad_w), (0, 0)), mode="edge")
    return np.ascontiguousarray(frame)
