"""The ``pibb-tl`` command: the subcommands and the exit codes (``_main``), what each accepts (``_args``).
"""

from __future__ import annotations

from ._args import EXIT_BAD_INPUT, EXIT_BROKEN_PIPE, EXIT_INTERRUPTED, EXIT_NOT_SATISFIED, EXIT_SATISFIED
from ._main import main

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_BROKEN_PIPE",
    "EXIT_INTERRUPTED",
    "EXIT_NOT_SATISFIED",
    "EXIT_SATISFIED",
    "main",
]
