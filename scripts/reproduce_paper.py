#!/usr/bin/env python3
"""Reproduce the paper's 2-D cases over 20 seeds; writes docs/reproduction/.

Usage: python scripts/reproduce_paper.py [--seeds 20] [--out docs/reproduction]
(the same as `pibb-tl reproduce`).
"""

import sys

from pibb_tl.cli import main

if __name__ == "__main__":
    sys.exit(main(["reproduce", *sys.argv[1:]]))
