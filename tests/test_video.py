"""Tests for `pibb_tl.video.write`: mp4 out, read back with imageio."""

from __future__ import annotations

import pathlib

import imageio.v2 as imageio
import numpy as np
import pytest

from pibb_tl import video


def _frames(n: int, height: int, width: int) -> list[np.ndarray]:
    """Smooth moving gradients: compress well, so content survives H.264."""
    yy, xx = np.mgrid[0:height, 0:width]
    frames = []
    for t in range(n):
        r = (xx * 255 // max(width - 1, 1) + 8 * t) % 256
        g = yy * 255 // max(height - 1, 1)
        b = np.full_like(xx, 40 + 5 * t)
        frames.append(np.stack([r, g, b], axis=-1).astype(np.uint8))
    return frames


def _read(path: pathlib.Path) -> list[np.ndarray]:
    reader = imageio.get_reader(str(path), format="FFMPEG")
    try:
        return [np.asarray(f) for f in reader]
    finally:
        reader.close()


def test_write_and_read_back(tmp_path: pathlib.Path) -> None:
    frames = _frames(12, 96, 128)
    path = video.write(frames, tmp_path / "sub" / "dir" / "clip.mp4", fps=24)
    assert path == tmp_path / "sub" / "dir" / "clip.mp4"
    assert path.is_file() and path.stat().st_size > 0
    back = _read(path)
    assert len(back) == len(frames)
    assert back[0].shape == (96, 128, 3)
    for original, decoded in zip(frames, back):
        error = np.abs(original.astype(int) - decoded.astype(int)).mean()
        assert error < 6.0, f"mean absolute error {error:.1f} after encoding"
    reader = imageio.get_reader(str(path), format="FFMPEG")
    try:
        assert reader.get_meta_data()["fps"] == pytest.approx(24)
    finally:
        reader.close()


def test_odd_size_is_padded(tmp_path: pathlib.Path) -> None:
    frames = _frames(3, 45, 61)
    back = _read(video.write(frames, tmp_path / "odd.mp4"))
    assert len(back) == 3
    assert back[0].shape == (46, 62, 3)
    error = np.abs(frames[1].astype(int) - back[1][:45, :61].astype(int)).mean()
    assert error < 6.0


def test_generator_input(tmp_path: pathlib.Path) -> None:
    back = _read(video.write((f for f in _frames(5, 32, 32)), tmp_path / "gen.mp4", fps=10))
    assert len(back) == 5


@pytest.mark.parametrize(
    ("frames", "message"),
    [
        ([], "no frames"),
        ([np.zeros((10, 10), np.uint8)], "frame 0"),
        ([np.zeros((10, 10, 4), np.uint8)], "frame 0"),
        ([np.zeros((10, 10, 3), np.float32)], "uint8"),
        ([np.zeros((10, 10, 3), np.uint8), np.zeros((12, 10, 3), np.uint8)], "same size"),
    ],
)
def test_bad_frames(tmp_path: pathlib.Path, frames: list[np.ndarray], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        video.write(frames, tmp_path / "bad.mp4")
    assert not (tmp_path / "bad.mp4").exists()


def test_bad_arguments(tmp_path: pathlib.Path) -> None:
    frames = _frames(2, 16, 16)
    with pytest.raises(ValueError, match="fps"):
        video.write(frames, tmp_path / "a.mp4", fps=0)
    with pytest.raises(ValueError, match=".mp4"):
        video.write(frames, tmp_path / "a.avi")
