"""One logging set-up for the command line: the kit's progress lines on stderr, as plain messages.

Library modules log through ``logging.getLogger(__name__)`` (below the ``paper_repro`` logger, which has a
``NullHandler``: a program that imports the kit and sets up no logging sees none of it). The CLI calls
:func:`configure_logging` once, with the level its ``--quiet`` / ``--verbose`` flags ask for.
"""

from __future__ import annotations

import logging
import sys

PACKAGE_LOGGER = "paper_repro"


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is when a record is emitted (pytest's capture swaps it per test)."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


def configure_logging(level: int = logging.INFO) -> None:
    """Send the kit's records at ``level`` and above to stderr, message text only; idempotent."""
    logger = logging.getLogger(PACKAGE_LOGGER)
    for handler in [h for h in logger.handlers if isinstance(h, _StderrHandler)]:
        logger.removeHandler(handler)
    handler = _StderrHandler()
    handler.setFormatter(logging.Formatter("%(message)s"))
    logger.addHandler(handler)
    logger.setLevel(level)
