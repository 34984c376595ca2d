#!/usr/bin/env python3
"""Regenerate the README's pictures under docs/images/ (about a minute).

Trains ``ur5e-reagent`` with seed 0 exactly as the README's first command
does, renders the episode, and keeps a frame from the end of the video, the
learning curve and the trajectory plot.

Usage: python scripts/make_docs_images.py [--out docs/images]
"""

import argparse
import shutil
import tempfile
from pathlib import Path

import imageio.v3 as iio

from pibb_tl.recording import episode_frames
from pibb_tl.training import save_result, train


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("docs/images"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        result = train("ur5e-reagent", seed=0, out_dir=tmp)
        paths = save_result(result, tmp)
        shutil.copy(paths["learning_curve"], args.out / "ur5e_reagent_learning_curve.png")
        shutil.copy(paths["trajectory"], args.out / "ur5e_reagent_trajectory.png")
    episode = episode_frames("ur5e-reagent", result.theta)
    iio.imwrite(args.out / "ur5e_reagent_frame.png", episode.frames[-1])
    print(f"wrote {args.out}/ur5e_reagent_frame.png, learning curve and trajectory; route {result.route}")


if __name__ == "__main__":
    main()
