#!/usr/bin/env python3
"""Render a saved result as an mp4.

Usage: python scripts/render_video.py TASK --theta DIR/theta.npy --out video.mp4 [--preset pretty]
(the same as `pibb-tl render`).
"""

import sys

from pibb_tl.cli import main

if __name__ == "__main__":
    sys.exit(main(["render", *sys.argv[1:]]))
