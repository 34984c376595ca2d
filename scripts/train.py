#!/usr/bin/env python3
"""Train a task and write its results, plots and (with --video) an mp4.

Usage: python scripts/train.py ur5e-reagent --video [--seed N] [--out DIR]
(the same as `pibb-tl train`).
"""

import sys

from pibb_tl.cli import main

if __name__ == "__main__":
    sys.exit(main(["train", *sys.argv[1:]]))
