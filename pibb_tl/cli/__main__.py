"""``python -m pibb_tl.cli``: the ``pibb-tl`` command."""

import sys

from pibb_tl.cli import main

sys.exit(main())
